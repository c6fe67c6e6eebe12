"""Session records as a BIDS dataset, written durably.

A results folder is a BIDS raw dataset:
- dataset_description.json (Name: the protocol's study, GeneratedBy: this software and its code
  fingerprint), README, participants.tsv + participants.json (a row per subject, kept up to date
  atomically), task-gaitsearch_beh.json (the column descriptions, inherited by every session);
- sub-<label>/ses-<label>/beh/sub-<label>_ses-<label>_task-gaitsearch_beh.tsv: one row per finished
  trial, columns in experiment/schema.py, each row appended, flushed and fsynced before the next
  trial starts, so a crash or kill loses at most the trial in progress (a row cut short by a crash,
  no final newline, is dropped on resume); and its .json sidecar with the session's own keys.
"""
from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import synthesis

from .schema import BIDS_VERSION, NAMES, PARTICIPANT_COLUMNS, TASK, cells, column_sidecar

_LABEL = re.compile(r"^[A-Za-z0-9]+$")


class RecordError(ValueError):
    """A session's files are missing, clash or do not match; the message says which file."""


class WriteError(RecordError):
    """A record could not be written (a full or read-only disk); what was written before is intact."""


def validate_label(kind: str, label: str) -> str:
    """BIDS labels are letters and digits only (here at most 64 of them)."""
    if not _LABEL.fullmatch(label or "") or len(label) > 64:
        raise RecordError(f"{kind} label {label!r} must be 1-64 letters and digits only (BIDS), e.g. 03")
    return label


def session_sidecar(protocol, stim, seed: int, trials: list, simulated: bool, **extra) -> dict:
    """A session's own sidecar (keys: experiment/schema.SESSION_KEYS), for run_session and simulate."""
    from stimuli.protocol import protocol_hash
    return {"TaskName": TASK, "Software": software(), "Protocol": protocol.path, "ProtocolSHA256": protocol.sha256,
            "ProtocolSettingsSHA256": protocol_hash(protocol), "ProtocolSettings": protocol.content(),
            "StimulusSet": str(stim.path), "StimulusManifestSHA256": stim.manifest_sha256(),
            "Seed": seed, "SeedFrom": "SHA-256 of '<study>/sub-<subject>/ses-<session>', first 63 bits",
            "Design": {"Trials": [t.as_dict() for t in trials]}, "Simulated": bool(simulated), **extra}


def session_paths(results: Path, subject: str, session: str) -> tuple[Path, Path]:
    stem = f"sub-{subject}_ses-{session}_task-{TASK}_beh"
    folder = Path(results) / f"sub-{subject}" / f"ses-{session}" / "beh"
    return folder / f"{stem}.tsv", folder / f"{stem}.json"


def stamp() -> str:
    """Now, as an ISO 8601 local time with its offset."""
    return dt.datetime.now(dt.timezone.utc).astimezone().isoformat(timespec="seconds")


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True,
                             timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.TimeoutExpired):
        return None


def software() -> dict:
    """Name, version and a SHA-256 over the source of the packages that make records."""
    h = hashlib.sha256()
    root = Path(synthesis.__file__).parent.parent
    for pkg in ("synthesis", "stimuli", "observers", "experiment", "simulation"):
        for f in sorted((root / pkg).glob("*.py")):
            h.update(f"{pkg}/{f.name}".encode())
            h.update(f.read_bytes())
    return {"Name": "gait-exaggeration", "Version": synthesis.__version__, "CodeSHA256": h.hexdigest()}


_README = """# {name}: gait search sessions

Sessions of the gait search task (Nakamura & Morishima, exaggerated gait), written by
gait-exaggeration {version} (run_session, or simulate for model observers). One row per trial in
sub-<label>/ses-<label>/beh/*_task-gaitsearch_beh.tsv; the columns are described in
task-gaitsearch_beh.json; each session's design, protocol, stimulus set and runs are in its own
.json sidecar. participants.tsv says which participants are model observers. Analyse with
`analyze <this folder>` (the report goes to derivatives/analysis/).
"""


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


TASK_DESCRIPTION = ("Gait search (Nakamura & Morishima): a target walker is shown alone as a stick figure, then six "
                    "walkers at once: the target at an exaggeration level m and five other walkers. The participant "
                    "clicks the figure that is the same person; the reaction time to the click on the target is "
                    "recorded.")


@dataclass(frozen=True)
class DatasetSource:
    """What a results dataset is of: the study, the instructions' language, the stimulus set."""

    study: str
    language: str
    stimulus_set: str
    manifest_sha256: str

    @classmethod
    def of(cls, protocol, stim) -> "DatasetSource":
        return cls(protocol.study.name, protocol.display.language, str(stim.path), stim.manifest_sha256())


def prepare_dataset(results: Path, source: DatasetSource) -> None:
    """Make `results` a BIDS raw dataset: its description (Name: the protocol's study, the stimulus
    set as its source), README, participants.json and the inherited task sidecar (task description,
    the participant's instructions, the column descriptions). Existing description and README are
    kept (the lab may have filled in authors, licence, ethics); the task sidecar is rewritten."""
    from .text import STRINGS
    results = Path(results)
    results.mkdir(parents=True, exist_ok=True)
    sw = software()
    description = results / "dataset_description.json"
    if not description.exists():
        write_json_atomic(description, {
            "Name": source.study, "BIDSVersion": BIDS_VERSION, "DatasetType": "raw",
            "GeneratedBy": [{"Name": sw["Name"], "Version": sw["Version"],
                             "Description": f"code SHA-256 {sw['CodeSHA256']}"}],
            "SourceDatasets": [{"URL": Path(source.stimulus_set).resolve().as_uri(),
                                "Version": f"stimulus manifest SHA-256 {source.manifest_sha256}"}]})
    if not (results / "README").exists():
        _write_text_atomic(results / "README", _README.format(name=source.study, version=sw["Version"]))
    write_json_atomic(results / f"task-{TASK}_beh.json", {
        "TaskName": TASK, "TaskDescription": TASK_DESCRIPTION,
        "Instructions": STRINGS[source.language]["instructions"], **column_sidecar()})
    if not (results / "participants.json").exists():
        write_json_atomic(results / "participants.json", PARTICIPANT_COLUMNS)
    if not (results / ".bidsignore").exists():
        # the copies run_session --force keeps of a replaced session
        _write_text_atomic(results / ".bidsignore", "*.bak-*\n")


def participants(results: Path) -> dict[str, str]:
    """participants.tsv as {participant_id: simulated ('1', '0' or 'n/a')}; empty when there is none."""
    path = Path(results) / "participants.tsv"
    rows = {}
    if path.exists():
        for line in path.read_text().splitlines()[1:]:
            parts = line.split("\t")
            if parts and parts[0]:
                rows[parts[0]] = parts[1] if len(parts) > 1 else "n/a"
    return rows


def _write_participants(results: Path, rows: dict[str, str]) -> None:
    _write_text_atomic(Path(results) / "participants.tsv",
                       "participant_id\tsimulated\n" + "".join(f"{k}\t{v}\n" for k, v in sorted(rows.items())))


def add_participant(results: Path, subject: str, simulated: bool) -> None:
    """Add sub-<subject> to participants.tsv (atomically: a new file renamed over the old one)."""
    rows = participants(results)
    rows[f"sub-{subject}"] = "1" if simulated else "0"
    _write_participants(results, rows)


def remove_simulated_participants(results: Path, subjects: list[str]) -> None:
    """Delete simulated participants' folders and rows. Refused (RecordError, before anything is
    deleted) if any of their sessions is not marked simulated: a person's records are never deleted."""
    folders = [Path(results) / f"sub-{subject}" for subject in subjects]
    for folder in folders:
        for sidecar in folder.glob("ses-*/beh/*_beh.json"):
            try:
                simulated = json.loads(sidecar.read_text()).get("Simulated") is True
            except (OSError, ValueError, AttributeError):
                simulated = False
            if not simulated:
                raise RecordError(f"{sidecar} is not marked simulated; nothing is deleted")
    rows = participants(results)
    for subject, folder in zip(subjects, folders):
        shutil.rmtree(folder)
        rows.pop(f"sub-{subject}", None)
    _write_participants(results, rows)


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


def check_header(path: Path) -> None:
    """RecordError unless the session table's header is this version's columns (a resumed session
    is appended to; rows of another layout would not fit its header)."""
    header = Path(path).read_text().partition("\n")[0].split("\t")
    if header != list(NAMES):
        lacking = [n for n in NAMES if n not in header]
        how = f"it lacks {', '.join(lacking)}" if lacking else "another order or more columns"
        raise RecordError(f"{path}: its columns are not this version's ({how}); finish the session with the "
                          "version that began it, or start a new session")


class TrialLog:
    """The TSV of one session, opened for appending finished trials (columns: experiment/schema.py).

    Written with unbuffered system calls (O_APPEND, write, fsync): no library buffer can hold part
    of a row and flush it later."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.columns = list(NAMES)
        new = not self.path.exists()
        if not new:
            self._drop_partial_row()
            check_header(self.path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        if new:
            try:
                self._write_line("\t".join(self.columns))
                fsync_dir(self.path.parent)
            except OSError:
                self.close()
                self.path.unlink(missing_ok=True)  # no headerless table for --resume to trip over
                raise

    def _drop_partial_row(self) -> None:
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            keep = data[: data.rfind(b"\n") + 1]
            with open(self.path, "r+b") as f:
                f.truncate(len(keep))
                os.fsync(f.fileno())

    def _write_line(self, line: str) -> None:
        size = os.fstat(self._fd).st_size
        data = memoryview((line + "\n").encode())
        try:
            while data:
                data = data[os.write(self._fd, data):]
            os.fsync(self._fd)
        except OSError:
            try:
                os.ftruncate(self._fd, size)  # no partial row left behind, where the system still allows it
                os.fsync(self._fd)
            except OSError:
                pass  # --resume and analyze drop a row cut short
            raise

    def append(self, row: dict) -> None:
        """Write one finished trial durably (flushed and fsynced) before returning. A failed write
        (a full disk, a removed drive) raises RecordError saying what is on disk."""
        try:
            line = "\t".join(cells(row))
        except ValueError as err:
            raise RecordError(f"{self.path}: {err}") from None
        try:
            self._write_line(line)
        except OSError as err:
            raise WriteError(f"cannot write trial {row.get('trial')} to {self.path}: {err.strerror or err}; the trials "
                              "before it are on disk") from None

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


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


@dataclass
class SessionStart:
    """A session ready to run: its files, sidecar (meta), whole trial list and the trials done."""

    tsv: Path
    sidecar: Path
    meta: dict
    trials: list
    done: set
    replaces: list = field(default_factory=list)  # the old session's files that --force moves aside

    def begin(self) -> None:
        """Move the replaced session's files to *.bak-<time>: only once the new session really starts,
        so a start refused after start_session (no display, figures that do not fit) leaves the old
        session where --resume finds it."""
        suffix = dt.datetime.now().strftime("%Y%m%dT%H%M%S")
        for path in self.replaces:
            if path.exists():
                shutil.move(path, path.with_name(path.name + f".bak-{suffix}"))
        self.replaces = []


def start_session(results: Path, protocol, stim, subject: str, session: str, *, resume: bool = False,
                  force: bool = False, simulated: bool = False, **sidecar_extra) -> SessionStart:
    """New, resumed or restarted (force) session of `subject`; the one place that decides.

    A session that exists is refused without resume or force; resume continues the recorded trial
    list if the protocol's settings and the stimulus set are the ones it started with; force keeps
    the old files as *.bak-<time>, moved by SessionStart.begin when the new session starts. A new
    session makes the results folder a BIDS dataset and adds the subject to participants.tsv.
    sidecar_extra: further keys of a new session's sidecar. Raises RecordError saying why.
    """
    from stimuli.protocol import protocol_hash

    from .design import TrialSpec, session_design
    results = Path(results)
    tsv, sidecar = session_paths(results, subject, session)
    if tsv.exists() and not (resume or force):
        raise RecordError(f"{tsv} exists: pass --resume to continue that session, or --force to start over "
                          "(the old files are kept as *.bak-<time>)")
    if resume:
        if not tsv.exists():
            raise RecordError(f"--resume: there is no session at {tsv}")
        try:
            meta = json.loads(sidecar.read_text())
            trials = [TrialSpec.from_dict(t) for t in meta["Design"]["Trials"]]
            settings, manifest = meta["ProtocolSettingsSHA256"], meta["StimulusManifestSHA256"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise RecordError(f"cannot resume {tsv}: its sidecar {sidecar.name} is missing or unreadable ({err}); "
                              "the trials recorded so far are in the TSV") from None
        problems = [what for what, same in (("the protocol's settings differ", settings == protocol_hash(protocol)),
                                            ("the stimulus set differs", manifest == stim.manifest_sha256())) if not same]
        if problems:
            raise RecordError(f"cannot resume {tsv}: {' and '.join(problems)} from the session's start")
        check_header(tsv)
        return SessionStart(tsv, sidecar, meta, trials, set(finished_trials(tsv)))
    missing = [m for m in protocol.stimuli.levels if m not in stim.levels]
    if missing:
        raise RecordError(f"the stimulus set {stim.path} has no stimuli at m = {missing} that the protocol asks for")
    prepare_dataset(results, DatasetSource.of(protocol, stim))
    add_participant(results, subject, simulated)
    tsv.parent.mkdir(parents=True, exist_ok=True)
    seed, trials = session_design(protocol, stim, subject, session)
    meta = session_sidecar(protocol, stim, seed, trials, simulated, **sidecar_extra)
    meta["Software"]["GitCommit"] = _git_commit()
    return SessionStart(tsv, sidecar, meta, trials, set(), [p for p in (tsv, sidecar) if p.exists()])
