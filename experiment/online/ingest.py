"""`import_online`: an online study's results into the BIDS records run_session writes.

    import_online RESULTS... --export DIR [--results DIR]

RESULTS are the page's own downloads (gait-sub-*_ses-*.jsonl), JATOS result files (the data of a
study result: the same JSON lines, appended one per trial) or JATOS archives (.jrzip / .zip, every
data.txt inside). Each line is {body, prev, hash}: the hash chain (experiment/online/web/experiment.js)
must hold, the session must come from this export (export_id), and every trial row must be the
trial the export planned for that subject and session (target, level, positions, phases). A file
that fails any check is refused by name, line and reason, and nothing is written for it.

A session is written once: through the record schema (experiment/schema.py: TrialLog, the
session's sidecar with Online = where it came from), in sub-<subject>/ses-<session>/beh/. A session
already imported with the same trials is left as it is; one with other trials is refused (nothing
already imported is changed). A session reloaded on a static host continues its chain with a
"resume" record and gets one entry in Runs per start or reload. A participant who stopped early is kept, marked incomplete
(Status "incomplete", TrialsFinished) and so reported by analyze.
"""
from __future__ import annotations

import argparse
import hashlib
import io
import json
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from ..design import TrialSpec
from ..records import (DatasetSource, RecordError, TrialLog, add_participant, prepare_dataset, session_paths, stamp,
                       validate_label, write_json_atomic)
from ..schema import NAMES, SchemaError, cells

# the row's fields that the plan fixes; the rest are the participant's answers and the timing
PLANNED = ("trial", "block", "practice", "target", "m", "distractors", "positions", "target_position")


class OnlineImportError(ValueError):
    """A result file cannot be imported; the message names the file and line."""


@dataclass
class OnlineSession:
    """One subject's session as the page recorded it."""

    source: str
    start: dict
    resumes: list[dict] = field(default_factory=list)  # a reload on a static host continues the chain
    rows: list[dict] = field(default_factory=list)
    frame_intervals: list[list[float]] = field(default_factory=list)
    end: dict | None = None

    @property
    def key(self) -> str:
        return f"{self.start['subject']}/{self.start['session']}"


def _texts(path: Path) -> list[tuple[str, str]]:
    """(name, text) of each result text in a file: the file itself, or each data file of an archive."""
    data = path.read_bytes()
    if zipfile.is_zipfile(io.BytesIO(data)):
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            return [(f"{path}:{n}", z.read(n).decode("utf-8")) for n in sorted(z.namelist())
                    if not n.endswith("/") and (n.endswith(".txt") or n.endswith(".jsonl"))]
    return [(str(path), data.decode("utf-8"))]


def parse(name: str, text: str) -> list[OnlineSession]:
    """The sessions in one result text (a chain may start again: JATOS appends study runs)."""
    sessions: list[OnlineSession] = []
    prev = ""
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{name}:{number}"
        try:
            outer = json.loads(line)
            body, link, digest = outer["body"], outer["prev"], outer["hash"]
            payload = json.loads(body)
        except (ValueError, KeyError, TypeError):
            raise OnlineImportError(f"{where}: not a result line of this experiment (expected JSON with body, prev, hash)") from None
        if hashlib.sha256((link + body).encode()).hexdigest() != digest:
            raise OnlineImportError(f"{where}: the line was changed after the page wrote it (its hash does not match)")
        kind = payload.get("type") if isinstance(payload, dict) else None
        if kind == "start":
            if link != "":
                raise OnlineImportError(f"{where}: a session start that continues another chain")
            sessions.append(OnlineSession(where, payload))
        elif link != prev or not sessions:
            raise OnlineImportError(f"{where}: a line is missing or out of order before this one (the chain is broken)")
        elif kind == "trial":
            sessions[-1].rows.append(payload.get("row"))
            sessions[-1].frame_intervals.append(payload.get("frame_intervals_ms") or [])
        elif kind == "resume":
            first = sessions[-1].start
            if any(payload.get(k) != first.get(k) for k in ("export_id", "subject", "session")):
                raise OnlineImportError(f"{where}: a resumed session that is not the one it continues")
            sessions[-1].resumes.append(payload)
        elif kind == "end":
            sessions[-1].end = payload
        else:
            raise OnlineImportError(f"{where}: unknown record type {kind!r}")
        prev = digest
    if not sessions:
        raise OnlineImportError(f"{name}: no session in this file")
    return sessions


@dataclass(frozen=True)
class Export:
    """The export folder a study ran from: study.json and the planned trial lists."""

    path: Path
    study: dict
    designs: dict

    @classmethod
    def open(cls, folder: str | Path) -> "Export":
        folder = Path(folder)
        try:
            study = json.loads((folder / "study.json").read_text())
            designs = json.loads((folder / study["files"]["designs"]["name"]).read_text())
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise OnlineImportError(f"{folder}: not an export_online folder ({err})") from None
        return cls(folder, study, designs)


def check(session: OnlineSession, export: Export) -> list[TrialSpec]:
    """The planned trials of a recorded session, after checking that it is the export's and that its
    rows are the planned trials. Raises OnlineImportError naming the file and what differs."""
    s, where = session.start, session.source
    if s.get("export_id") != export.study["export_id"]:
        raise OnlineImportError(f"{where}: recorded with another export (export_id {str(s.get('export_id'))[:12]}, "
                           f"this one {export.study['export_id'][:12]}): another protocol, stimulus set or trial list")
    try:
        validate_label("subject", str(s.get("subject")))
        validate_label("session", str(s.get("session")))
    except RecordError as err:
        raise OnlineImportError(f"{where}: {err}") from None
    plan = export.designs["sessions"].get(session.key)
    if plan is None:
        raise OnlineImportError(f"{where}: the export planned no session {session.key}")
    specs = [TrialSpec.from_dict(t) for t in plan]
    by_number = {t["trial"]: t for t in plan}
    seen = set()
    for k, row in enumerate(session.rows):
        if not isinstance(row, dict) or set(row) != set(NAMES):
            raise OnlineImportError(f"{where}: trial record {k + 1} does not have the record schema's columns")
        want = by_number.get(row["trial"])
        if want is None or row["trial"] in seen:
            raise OnlineImportError(f"{where}: trial {row['trial']} was not planned, or appears twice")
        seen.add(row["trial"])
        try:
            bad = [f for f in PLANNED if (row[f] != want[f] if f != "m" else abs(float(row[f]) - want[f]) > 1e-9)]
        except (TypeError, ValueError):
            bad = ["m"]
        if bad:
            raise OnlineImportError(f"{where}: trial {row['trial']} differs from the planned trial in {', '.join(bad)}")
        try:
            cells(row)
            rt = row["rt"]
            if rt is not None and not (isinstance(rt, (int, float)) and 0 <= rt < float("inf")):
                raise SchemaError(f"column rt must be seconds >= 0 or null, got {rt!r}")
        except (SchemaError, TypeError, ValueError) as err:
            raise OnlineImportError(f"{where}: trial {row['trial']}: {err}") from None
    return specs


def write(session: OnlineSession, export: Export, results: Path) -> str:
    """Write one checked session; returns 'imported', 'unchanged' (already imported) or raises."""
    specs = check(session, export)
    s = session.start
    subject, ses = str(s["subject"]), str(s["session"])
    tsv, sidecar = session_paths(results, subject, ses)
    text = _table(session.rows)
    if tsv.exists():
        if tsv.read_text() == text:
            return "unchanged"
        raise OnlineImportError(f"{session.source}: {tsv} already holds other trials of sub-{subject} ses-{ses}; "
                                "nothing was changed (an imported session is never overwritten)")
    study = export.study
    prepare_dataset(results, DatasetSource(study["study"], study["language"], study["stimulus_set"]["path"],
                                           study["stimulus_set"]["manifest_sha256"]))
    simulated = bool(s.get("simulated"))
    add_participant(results, subject, simulated)
    tsv.parent.mkdir(parents=True, exist_ok=True)
    log = TrialLog(tsv)
    try:
        for row in session.rows:
            log.append(row)
    finally:
        log.close()
    finished = len(session.rows)
    status = session.end.get("status") if session.end else None
    complete = finished == len(specs)
    meta = dict(study["sidecar"])
    runs = [s] + session.resumes  # one run per start or reload, as run_session has one per --resume
    meta.update(
        Seed=export.designs["seeds"][session.key], Design={"Trials": [t.as_dict() for t in specs]}, Simulated=simulated,
        Speed=s.get("speed"), Autopilot=simulated,
        **({"Observer": s.get("observer"), "ObserverSeed": export.designs["seeds"][session.key]} if simulated else {}),
        Online={"Export": str(export.path), "ExportId": study["export_id"], "ResultFile": session.source,
                "ImportedAt": stamp(), "UserAgent": s.get("user_agent"), "Jatos": s.get("jatos"),
                "Calibration": s.get("calibration"), "PxPerCm": s.get("px_per_cm"),
                "FrameIntervalsMs": session.frame_intervals},
        Runs=[{"Start": r.get("started"), "Status": "resumed" if k + 1 < len(runs) else (status or "cut off"),
               "Display": {"Mode": "browser", "Resolution": r.get("window_px"), "ScreenPx": r.get("screen_px"),
                           "DevicePixelRatio": r.get("device_pixel_ratio"), "MeasuredRefreshHz": r.get("refresh_hz"),
                           "PixelsPerDegree": r.get("ppd"), "PxPerCm": r.get("px_per_cm"), "FigureScale": 1.0}}
              for k, r in enumerate(runs)],
        Status="completed" if complete else "incomplete", StartTime=s.get("started"),
        EndTime=(session.end or {}).get("ended"), TrialsFinished=finished)
    write_json_atomic(sidecar, meta)
    return "imported" if complete else "imported (incomplete)"


def _table(rows: list[dict]) -> str:
    """The TSV text TrialLog writes for these rows (to compare with an existing import)."""
    return "\n".join(["\t".join(NAMES)] + ["\t".join(cells(r)) for r in rows]) + "\n"


def import_files(paths: list[Path], export: Export, results: Path) -> list[tuple[str, str]]:
    """(session source, outcome) for every session in `paths`. Every file is parsed and checked
    before anything is written, so a refused file leaves the results as they were."""
    sessions = []
    for path in paths:
        try:
            texts = _texts(Path(path))
        except (OSError, UnicodeDecodeError, zipfile.BadZipFile) as err:
            raise OnlineImportError(f"{path}: cannot be read ({err})") from None
        for name, text in texts:
            for session in parse(name, text):
                check(session, export)
                sessions.append(session)
    keys = [s.key for s in sessions]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        where = "; ".join(f"{k}: " + ", ".join(s.source for s in sessions if s.key == k) for k in twice)
        raise OnlineImportError(f"the same session appears more than once ({where}); import one of each")
    for s in sessions:  # before anything is written
        tsv, _ = session_paths(Path(results), str(s.start["subject"]), str(s.start["session"]))
        if tsv.exists() and tsv.read_text() != _table(s.rows):
            raise OnlineImportError(f"{s.source}: {tsv} already holds other trials of sub-{s.start['subject']} "
                                    f"ses-{s.start['session']}; nothing was changed (an imported session is never "
                                    "overwritten)")
    return [(s.source, write(s, export, Path(results))) for s in sessions]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="import_online", description="Import online results as BIDS session records.")
    ap.add_argument("files", nargs="+", help="result files: the page's .jsonl downloads, JATOS data or .jrzip/.zip archives")
    ap.add_argument("--export", required=True, help="the export_online folder the study ran from")
    ap.add_argument("--results", default="results", help="results folder (default ./results)")
    args = ap.parse_args(argv)
    try:
        outcomes = import_files([Path(f) for f in args.files], Export.open(args.export), Path(args.results))
    except (OnlineImportError, RecordError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"error: cannot write {err.filename or args.results}: {err.strerror or err}", file=sys.stderr)
        return 2
    for source, outcome in outcomes:
        print(f"{outcome}: {source}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
