"""Session records, BIDS-style: one TSV row per finished trial, written durably, plus a JSON sidecar.

results/sub-<label>/ses-<label>/sub-<label>_ses-<label>_task-gaitsearch_beh.tsv and .json.
Each row is appended, flushed and fsynced before the next trial starts, so a crash or kill loses
at most the trial in progress. A row cut short by a crash (no final newline) is dropped on resume.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

TASK = "gaitsearch"

COLUMNS = {
    "subject": "participant label (BIDS sub-<label>)",
    "session": "session label (BIDS ses-<label>)",
    "trial": "trial number in the session, 1-based, practice trials first",
    "block": "0 for practice trials, then 1, 2, ... (a break between blocks)",
    "practice": "1 for a practice trial, 0 otherwise",
    "target": "the target walker",
    "m": "exaggeration level of the target in the search display (m = -4 mean walk, 0 the walker, 4 double)",
    "distractors": "JSON list of the distractor walkers (their m = 0 reconstructions)",
    "positions": "JSON list: the walker at each display position 0..n-1",
    "target_position": "display position of the target",
    "rt": "seconds from the search display's onset to the click on the target (n/a when it timed out)",
    "correct": "1 if the first click hit the target, else 0",
    "n_clicks": "clicks during the search",
    "clicks": "JSON list of [time_s, position] per click, time from the search onset, position null outside the figures",
    "onset_time": "search display onset, seconds on the session clock (CLOCK_MONOTONIC)",
    "dropped_frames": "frames of this trial's displays that took over 1.5 refresh periods",
    "max_frame_interval_ms": "longest frame interval of the trial, milliseconds",
    "timed_out": "1 if the search ended at trial.search_timeout_s without a click on the target",
    "click_clock": "how click times were taken: x-server (event timestamps), poll (when glfw delivered the event), "
                   "scheduled (the offscreen autopilot's click times) or simulated (simulate, no display)",
    "simulated": "1 when a model observer or the autopilot answered, 0 for a person",
}

_LABEL = re.compile(r"^[A-Za-z0-9]+$")


class RecordError(ValueError):
    """A session's files are missing, clash or do not match; the message says which file."""


def validate_label(kind: str, label: str) -> str:
    """BIDS labels are letters and digits only."""
    if not _LABEL.match(label or ""):
        raise RecordError(f"{kind} label {label!r} must be letters and digits only (BIDS), e.g. 03")
    return label


def session_paths(results: Path, subject: str, session: str) -> tuple[Path, Path]:
    stem = f"sub-{subject}_ses-{session}_task-{TASK}_beh"
    folder = Path(results) / f"sub-{subject}" / f"ses-{session}"
    return folder / f"{stem}.tsv", folder / f"{stem}.json"


def _cell(value) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return f"{value:.6f}"
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, separators=(",", ":"))
    text = str(value)
    if "\t" in text or "\n" in text:
        raise RecordError(f"a value may not contain tabs or newlines: {text!r}")
    return text


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_json_atomic(path: Path, data: dict) -> None:
    """Write JSON so that a crash leaves either the old or the new file, never half of one."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


class TrialLog:
    """The TSV of one session, opened for appending finished trials."""

    def __init__(self, path: Path, columns: list[str] = list(COLUMNS)):
        self.path = Path(path)
        self.columns = columns
        new = not self.path.exists()
        if not new:
            self._drop_partial_row()
        self._file = open(self.path, "a", newline="")
        if new:
            self._write_line("\t".join(columns))
            fsync_dir(self.path.parent)

    def _drop_partial_row(self) -> None:
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            keep = data[: data.rfind(b"\n") + 1]
            with open(self.path, "r+b") as f:
                f.truncate(len(keep))
                os.fsync(f.fileno())

    def _write_line(self, line: str) -> None:
        self._file.write(line + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def append(self, row: dict) -> None:
        """Write one finished trial durably (flushed and fsynced) before returning."""
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise RecordError(f"{self.path}: row lacks {', '.join(missing)}")
        self._write_line("\t".join(_cell(row[c]) for c in self.columns))

    def close(self) -> None:
        self._file.close()


def finished_trials(path: Path) -> list[int]:
    """Trial numbers of the complete rows of a session TSV (a row cut short by a crash is ignored)."""
    lines = Path(path).read_text().split("\n")
    if not lines or not lines[0]:
        return []
    header = lines[0].split("\t")
    if "trial" not in header:
        raise RecordError(f"{path}: no 'trial' column in the header")
    k = header.index("trial")
    complete = lines[1:-1]  # the last element follows the final newline: empty, or a cut-short row
    out = []
    for number, line in enumerate(complete, start=2):
        cells = line.split("\t")
        if len(cells) != len(header):
            raise RecordError(f"{path}:{number}: expected {len(header)} columns, found {len(cells)}")
        out.append(int(cells[k]))
    return out
