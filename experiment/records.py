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

import contextlib
import datetime as dt
import fcntl
import hashlib
import json
import os
import re
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import synthesis

from .schema import BIDS_VERSION, NAMES, PARTICIPANT_COLUMNS, TASK, cells, column_sidecar
from synthesis.commands import CommandError

_LABEL = re.compile(r"^[A-Za-z0-9]+$")


class RecordError(CommandError, ValueError):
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


def run_entry(start: str | None, display: dict, status: str = "running", end: str | None = None,
              first_trial: int | None = None, in_progress: int | None = None,
              display_changes: list[dict] | None = None) -> dict:
    """One entry of a sidecar's Runs: a start or a resume of the session (run_session), a page load
    or reload (import_online), a simulated run (simulate). InProgressTrial: the trial shown and not
    committed when the run ended (run_session; None between trials, or where it is not known): a
    later run shows it again, its row's interruptions counting this showing. DisplayChanges: each
    change of the display during a trial (online: {Trial, Kinds, WindowPx, DevicePixelRatio,
    Visibility, At}; the trial was paused and shown again). Online, Display.FullScreen: {AtStart,
    Refused, Changes [{On, Refused, WindowPx, At}]}."""
    return {"Start": start, "End": end, "Status": status, "FirstTrial": first_trial, "InProgressTrial": in_progress,
            "Display": display, "DisplayChanges": list(display_changes or [])}


def end_session(meta: dict, finished: int, status: str, end: str | None) -> dict:
    """The keys every writer sets as a session's run ends: Status (completed when every planned
    trial is recorded, whatever ended the run; else `status`: aborted, incomplete), EndTime and
    TrialsFinished (rows in the table). Returns `meta`, changed."""
    planned = len(meta["Design"]["Trials"])
    meta.update(Status="completed" if finished == planned else status, EndTime=end, TrialsFinished=finished)
    return meta


def _header_line() -> str:
    return "\t".join(NAMES)


def _row_line(row: dict) -> str:
    return "\t".join(cells(row))


def table_text(rows: list[dict]) -> str:
    """The whole table TrialLog writes for these rows (header, then one line per row)."""
    return "".join(line + "\n" for line in [_header_line()] + [_row_line(r) for r in rows])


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
    """Name, version and a SHA-256 over all code that makes a record: the packages' Python source at
    every depth (experiment/online too), the page's own files and the jsPsych version the page is
    built with (package-lock.json); node_modules follows from that lock."""
    h = hashlib.sha256()
    root = Path(synthesis.__file__).parent.parent
    web = root / "experiment" / "online" / "web"
    files = [f for pkg in ("synthesis", "stimuli", "observers", "experiment", "simulation")
             for f in (root / pkg).rglob("*.py") if "node_modules" not in f.parts]
    files += [f for f in web.iterdir() if f.suffix in (".js", ".html") or f.name == "package-lock.json"]
    for f in sorted(files):
        h.update(f.relative_to(root).as_posix().encode())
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
    """Write a file so that a crash leaves either the old or the new one, never half of one. The
    temporary file is the writing process's own (two writers never share one) and is removed if the
    write fails or is interrupted."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    fsync_dir(path.parent)


TASK_DESCRIPTION = ("Gait search (Nakamura & Morishima): a target walker is shown alone as a stick figure, then six "
                    "walkers at once: the target at an exaggeration level m and five other walkers. The participant "
                    "clicks the figure that is the same person; the reaction time to the click on the target is "
                    "recorded.")


@dataclass(frozen=True)
class DatasetSource:
    """What a results dataset is of: the study, the participant's instructions, the stimulus set."""

    study: str
    instructions: str
    stimulus_set: str
    manifest_sha256: str

    @classmethod
    def of(cls, protocol, stim) -> "DatasetSource":
        from .task import strings
        return cls(protocol.study.name, strings(protocol)["instructions"], str(stim.path), stim.manifest_sha256())


# the files that make a folder one of this project's other kinds: never a results folder
OTHER_KINDS = (("manifest.json", "gait-stimuli/", "a stimulus set (build_stimuli)"),
               ("study.json", "gait-online/", "an online study's export (export_online)"))


def check_study(results: Path, study: str) -> None:
    """RecordError where `results` is already the dataset of another study (its description's Name),
    is a stimulus set or an online export, or has a description that is not JSON (named by file and
    line); called before a writer makes anything there, its lock files included."""
    results = Path(results)
    for marker, prefix, kind in OTHER_KINDS:
        try:
            fmt = json.loads((results / marker).read_text()).get("format", "")
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(fmt, str) and fmt.startswith(prefix):
            raise RecordError(f"{results} is {kind} ({results / marker}), not a results folder: a session recorded "
                              "there would be lost when it is built or exported again; give --results a folder of "
                              "its own")
    description = results / "dataset_description.json"
    if not description.exists():
        return
    try:
        name = json.loads(description.read_text()).get("Name")
    except json.JSONDecodeError as err:
        raise RecordError(f"{description}:{err.lineno}: not valid JSON ({err.msg}, column {err.colno}); it says "
                          "which study this results folder holds: correct it (or move it away) and run again") from None
    except (OSError, ValueError, AttributeError):
        name = None
    if isinstance(name, str) and name and name != study:
        raise RecordError(f"{results} is the dataset of the study {name!r} ({description}); this protocol's study is "
                          f"{study!r}: give this study its own --results folder (analyze cannot pool the two)")


def alike_participant(results: Path, subject: str) -> str | None:
    """The existing participant whose label differs from `subject` only by case or leading zeros
    (sub-01 for 1, sub-AB for ab), None where there is none or `subject` itself exists."""
    folders = [p.name.removeprefix("sub-") for p in Path(results).glob("sub-*") if p.is_dir()]
    if subject in folders:
        return None
    key = lambda label: (label.lstrip("0") or "0").lower()
    return next((f for f in sorted(folders) if key(f) == key(subject)), None)


def check_before_start(results: Path, study: str, subject: str, session: str, *, resume: bool = False,
                       alike: bool = False) -> None:
    """What a results folder says before a session's set is built or its display opened: another
    study's, another kind of folder (:func:`check_study`), a label that looks like an existing
    participant's (refused unless `alike`: on a case-insensitive disk the two would share a folder),
    and --resume with no session to resume. RecordError saying what to give."""
    results = Path(results)
    check_study(results, study)
    other = alike_participant(results, subject)
    if other is not None and not alike:
        raise RecordError(f"--subject {subject} looks like the existing participant sub-{other} ({results / f'sub-{other}'}): "
                          f"give --subject {other} to record them, or --alike-label to record a new participant "
                          f"labelled {subject}")
    tsv, _ = session_paths(results, subject, session)
    if resume and not tsv.exists():
        raise RecordError(f"nothing to resume: there is no session {session} of sub-{subject} in {results} ({tsv}); "
                          "run the same command without --resume to start it")


def prepare_dataset(results: Path, source: DatasetSource) -> None:
    """Make `results` a BIDS raw dataset: its description (Name: the protocol's study, the stimulus
    set as its source), README, participants.json and the inherited task sidecar (task description,
    the participant's instructions, the column descriptions). Existing description and README are
    kept (the lab may have filled in authors, licence, ethics); the task sidecar is rewritten."""
    results = Path(results)
    _read_participants(results)  # a participants.tsv that cannot be kept as it is stops us before anything is written
    check_study(results, source.study)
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
        "Instructions": source.instructions, **column_sidecar()})
    _describe_participant_columns(results)
    if not (results / ".bidsignore").exists():
        # the copies run_session --force keeps of a replaced session, and the writers' lock files
        _write_text_atomic(results / ".bidsignore", f"*.bak-*\n{LOCKS}/\n")


LOCKS = ".locks"  # the dataset's lock files (hidden, so BIDS tools pass over them)


class Busy(RecordError):
    """Another process holds the lock on what this one would write."""


@contextlib.contextmanager
def hold(lock: Path, what: str, wait: bool):
    """An exclusive lock on `lock` (a file, made if missing) for the block: `wait` until it is free
    (saying so on stderr), or raise Busy naming `what` and the process that holds it. The system
    releases it when its holder ends, killed or not, so a crash never leaves it held."""
    lock = Path(lock)
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(f)
            if not wait:
                raise Busy(f"{what} is being written by {holder}; wait for it to end (a killed one frees it at once)") \
                    from None
            import sys
            print(f"waiting for {holder}, which is writing {what}", file=sys.stderr)
            fcntl.flock(f, fcntl.LOCK_EX)
        f.seek(0)
        f.truncate()
        f.write(f"process {os.getpid()} since {stamp()}")
        f.flush()
        try:
            yield
        finally:
            f.seek(0)
            f.truncate()
            fcntl.flock(f, fcntl.LOCK_UN)


def _holder(f) -> str:
    """Who holds a lock, as the holder wrote it; a holder that has just taken the lock has not
    written itself yet, so it is given a moment (up to 0.5 s)."""
    deadline = time.monotonic() + 0.5
    while True:
        f.seek(0)
        text = f.read().strip()
        if text or time.monotonic() > deadline:
            return text or "another process"
        time.sleep(0.01)


def session_lock(results: Path, subject: str, session: str):
    """The lock one session's writer holds while it writes (run_session, simulate, import_online):
    a second writer of the same subject and session is refused at once."""
    return hold(Path(results) / LOCKS / f"sub-{subject}_ses-{session}.lock", f"sub-{subject} ses-{session}", wait=False)


def _participants_lock(results: Path):
    return hold(Path(results) / LOCKS / "participants.lock", "participants.tsv", wait=True)


@dataclass
class _ParticipantsTable:
    """participants.tsv as its bytes have it, so that a rewrite changes only the cells this package
    sets: the header and every row as their cells' own text (a spreadsheet's quotes kept), the
    byte-order mark and the line ending the file was saved with (Excel, Notepad: a BOM and CRLF)."""

    header: list[str]
    rows: list[dict]
    bom: bool = False
    newline: str = "\n"
    header_cells: list[str] = field(default_factory=list)  # the header as written, quotes and all


def _unquoted(cell: str) -> str:
    """A cell's value: a spreadsheet quotes a cell that holds quotes and doubles them inside."""
    if len(cell) >= 2 and cell[0] == cell[-1] == '"':
        return cell[1:-1].replace('""', '"')
    return cell


def _participant_id(row: dict) -> str:
    return _unquoted(row.get("participant_id") or "")


def _read_participants(results: Path) -> _ParticipantsTable:
    """participants.tsv, every column and cell a lab wrote kept as text. RecordError, naming the
    file and line, for a file that is not UTF-8 or whose rows have more or fewer cells than its
    header: nothing can be added to it without changing a lab's cells, so nothing is."""
    path = Path(results) / "participants.tsv"
    if not path.exists():
        return _ParticipantsTable(["participant_id", "simulated"], [])
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[:err.start].count(b"\n") + 1
        raise RecordError(f"{path}, line {line}: not UTF-8 (byte {data[err.start]:#04x}; a spreadsheet saved it as "
                          "Latin-1 or Windows-1252?): save it as UTF-8 (\"CSV UTF-8\" or \"Unicode text\"); nothing "
                          "was changed") from None
    bom = text.startswith("\ufeff")
    text = text.removeprefix("\ufeff")
    raw = text.split("\n")
    ended = [line for line in raw[:-1] if line]
    newline = "\r\n" if ended and all(line.endswith("\r") for line in ended) else "\n"  # a mixed file: "\n"
    lines = [line.removesuffix("\r") for line in raw]
    header_cells = lines[0].split("\t")
    header = [_unquoted(c) for c in header_cells]
    if "participant_id" not in header:
        raise RecordError(f"{path}, line 1: the header has no participant_id column (BIDS requires it first), got "
                          f"{', '.join(header)}; nothing was changed")
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split("\t")
        if len(cells) != len(header):
            raise RecordError(f"{path}, line {n}: {len(cells)} cells under a header of {len(header)}: a cell with a tab "
                              "or a row cut short or run on; mend that line (nothing was changed)")
        rows.append(dict(zip(header, cells)))
    return _ParticipantsTable(header, rows, bom, newline, header_cells)


def participants(results: Path) -> dict[str, str]:
    """participants.tsv as {participant_id: simulated ('1', '0' or 'n/a')}; empty when there is none."""
    return {_participant_id(r): _unquoted(r.get("simulated") or "") or "n/a" for r in _read_participants(results).rows
            if _participant_id(r)}


def _write_participants(results: Path, table: _ParticipantsTable) -> None:
    head = table.header_cells + table.header[len(table.header_cells):]
    # a cell the lab left empty stays empty; only a column new to a row is n/a there
    lines = ["\t".join(head)] + ["\t".join(r[k] if r.get(k) is not None else "n/a" for k in table.header)
                                  for r in table.rows]
    _write_text_atomic(Path(results) / "participants.tsv",
                       ("\ufeff" if table.bom else "") + table.newline.join(lines) + table.newline)


def _describe_participant_columns(results: Path) -> None:
    """participants.json describes this package's columns; a lab's own descriptions are kept, and a
    participants.json that cannot be read is refused rather than written over."""
    path = Path(results) / "participants.json"
    try:
        have = json.loads(path.read_text(encoding="utf-8-sig")) if path.exists() else {}
    except (ValueError, UnicodeDecodeError) as err:
        raise RecordError(f"{path}: not a JSON object this package can add its columns to ({err}); mend it or move it "
                          "aside (nothing was changed)") from None
    if not isinstance(have, dict):
        raise RecordError(f"{path}: a JSON {type(have).__name__}, not an object of column descriptions; mend it or move "
                          "it aside (nothing was changed)")
    missing = {k: v for k, v in PARTICIPANT_COLUMNS.items() if k not in have}
    if missing or not path.exists():
        write_json_atomic(path, {**have, **missing})


def add_participant(results: Path, subject: str, simulated: bool) -> None:
    """Add sub-<subject> to participants.tsv, or set its `simulated` cell, under the dataset's lock:
    every other row and every column a lab added (age, sex, ...) is kept, and participants.json
    keeps the lab's descriptions. Written atomically (a new file renamed over the old one)."""
    with _participants_lock(results):
        table = _read_participants(results)
        if "simulated" not in table.header:
            table.header.append("simulated")
        pid = f"sub-{subject}"
        row = next((r for r in table.rows if _participant_id(r) == pid), None)
        if row is None:
            row = {k: "n/a" for k in table.header} | {"participant_id": pid}
            table.rows.append(row)
        value = "1" if simulated else "0"
        if _unquoted(row.get("simulated") or "") != value:
            row["simulated"] = value
        _write_participants(results, table)
        _describe_participant_columns(results)


def session_is_simulated(results: Path, subject: str, session: str) -> bool | None:
    """What a session's own records say about who answered: True when its sidecar, its table's
    `simulated` column and participants.tsv all say a model observer; False when all that say
    anything say a person. RecordError when they disagree (nothing is decided on them); None when
    there is no such session."""
    tsv, sidecar = session_paths(results, subject, session)
    if not tsv.exists() and not sidecar.exists():
        return None
    says: dict[str, bool] = {}
    if sidecar.exists():
        try:
            value = json.loads(sidecar.read_text()).get("Simulated")
        except (OSError, ValueError, AttributeError):
            value = None
        if isinstance(value, bool):
            says[str(sidecar)] = value
    if tsv.exists():
        lines = tsv.read_text().split("\n")
        header = lines[0].split("\t")
        if "simulated" in header:
            k = header.index("simulated")
            values = {line.split("\t")[k] for line in lines[1:-1] if len(line.split("\t")) == len(header)}
            if values <= {"1"} and values:
                says[str(tsv)] = True
            elif values <= {"0"} and values:
                says[str(tsv)] = False
            elif values:
                says[str(tsv)] = None
    row = participants(results).get(f"sub-{subject}")
    if row in ("0", "1"):
        says["participants.tsv"] = row == "1"
    if not says or None in says.values() or len(set(says.values())) > 1:
        raise RecordError(f"sub-{subject} ses-{session}: its records do not agree on whether a person or a model "
                          f"observer answered ({'; '.join(f'{k}: {v}' for k, v in says.items()) or 'none says'}); "
                          "nothing is replaced or deleted")
    return next(iter(says.values()))


def remove_simulated_participants(results: Path, subjects: list[str]) -> None:
    """Delete simulated participants' folders and rows. Refused (RecordError, before anything is
    deleted) unless every session of theirs says, in all its records, that a model observer
    answered: a person's records are never deleted."""
    folders = [Path(results) / f"sub-{subject}" for subject in subjects]
    for subject, folder in zip(subjects, folders):
        for ses in sorted(folder.glob("ses-*")):
            if session_is_simulated(results, subject, ses.name.removeprefix("ses-")) is False:
                raise RecordError(f"{ses} is a person's session (its records say so); nothing is deleted")
        if not list(folder.glob("ses-*/beh/*_beh.*")) and participants(results).get(f"sub-{subject}") != "1":
            raise RecordError(f"{folder} holds no session that says it is simulated; nothing is deleted")
    with _participants_lock(results):
        table = _read_participants(results)
        gone = set()
        for subject, folder in zip(subjects, folders):
            if _remove_own_files(folder, f"_task-{TASK}_beh."):
                gone.add(f"sub-{subject}")
        table.rows = [r for r in table.rows if _participant_id(r) not in gone]
        _write_participants(results, table)


def _remove_own_files(folder: Path, mark: str) -> bool:
    """Delete the files under `folder` whose names hold `mark` (this task's tables, sidecars and
    their *.bak-*), then the folders left empty; a file another tool wrote stays, with its folders.
    True when nothing is left."""
    for path in folder.rglob("*"):
        if path.is_file() and mark in path.name:
            path.unlink()
    for path in sorted(folder.rglob("*"), key=lambda p: -len(p.parts)):
        if path.is_dir() and not any(path.iterdir()):
            path.rmdir()
    if not any(folder.iterdir()):
        folder.rmdir()
        return True
    return False


def write_session(results: Path, subject: str, session: str, rows: list[dict], meta: dict) -> None:
    """Write a whole session at once (simulate, import_online): its table (through TrialLog, the
    one table format) and its sidecar go into a temporary folder beside beh/, which then replaces
    beh/ (:func:`replace_folder`), so a reader, or a rerun after a kill, finds the old session whole
    or the new one whole, never a table without its sidecar. Every other file in beh/ (a lab's
    questionnaire, another task's table, a kept *.bak-*) is carried into the new folder first, as a
    hard link (a copy where the file system has none), so the swap keeps it and a kill at any moment
    leaves it in beh/. The caller holds the session's lock."""
    tsv, sidecar = session_paths(results, subject, session)
    beh = tsv.parent
    beh.parent.mkdir(parents=True, exist_ok=True)
    for stale in beh.parent.glob(".beh.partial-*"):  # a killed writer's (the lock says none is running)
        shutil.rmtree(stale, ignore_errors=True)
    tmp = beh.parent / f".beh.partial-{os.getpid()}"
    tmp.mkdir()
    try:
        log = TrialLog(tmp / tsv.name)
        try:
            for row in rows:
                log.append(row)
        finally:
            log.close()
        write_json_atomic(tmp / sidecar.name, meta)
        _carry_foreign(beh, tmp, {tsv.name, sidecar.name})
        replace_folder(tmp, beh)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _carry_foreign(old: Path, new: Path, ours: set[str]) -> None:
    """Link (or copy) every file under `old` but the top-level `ours` into the same place under `new`."""
    if not old.is_dir():
        return
    for path in sorted(old.rglob("*")):
        rel = path.relative_to(old)
        if len(rel.parts) == 1 and rel.name in ours:
            continue
        dest = new / rel
        if path.is_dir() and not path.is_symlink():
            dest.mkdir(parents=True, exist_ok=True)
            continue
        dest.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.link(path, dest, follow_symlinks=False)
        except OSError:
            shutil.copy2(path, dest, follow_symlinks=False)


def replace_folder(new: Path, old: Path) -> None:
    """Put the folder `new` in the place of `old` (which may not exist) so that a reader sees the old
    folder whole or the new one whole: the two are exchanged in one system call (renameat2,
    RENAME_EXCHANGE) and the old is removed; where the system cannot exchange, renamed one after the
    other (the place is then empty for an instant, never half written)."""
    new, old = Path(new), Path(old)
    if not old.exists():
        os.replace(new, old)
    elif not _exchange(new, old):
        trash = old.with_name(f".{old.name}.old-{os.getpid()}")
        os.replace(old, trash)
        os.replace(new, old)
        new = trash
    shutil.rmtree(new, ignore_errors=True)
    fsync_dir(old.parent)


def _exchange(a: Path, b: Path) -> bool:
    import ctypes
    import ctypes.util
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(str(a)), at_fdcwd, os.fsencode(str(b)), exchange) == 0


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_json_atomic(path: Path, data: dict) -> None:
    """Write JSON so that a crash leaves either the old or the new file, never half of one."""
    _write_text_atomic(Path(path), json.dumps(data, indent=1))


def check_header(path: Path) -> None:
    """RecordError unless the session table's header is this version's columns (a resumed session
    is appended to; rows of another layout would not fit its header)."""
    text = Path(path).read_text()
    if not text.strip():
        raise RecordError(f"{path} is empty (0 rows, no header): no trial of it was recorded; start the session "
                          "again with --force (the empty file is kept as *.bak-<time>)")
    header = text.partition("\n")[0].split("\t")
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
        new = not self.path.exists()
        if not new:
            self._drop_partial_row()
            check_header(self.path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        if new:
            try:
                self._write_line(_header_line())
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
            line = _row_line(row)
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


def _recorded_in_order(tsv: Path, planned: list[int]) -> list[int]:
    """The trials a session's table holds, which must be the first of its plan in order (RecordError
    naming the ones missing: a row deleted by hand is never run again out of order)."""
    recorded = finished_trials(tsv)
    expected = planned[:len(recorded)]
    if recorded != expected:
        gone = sorted(set(expected) - set(recorded))
        raise RecordError(f"cannot resume {tsv}: its rows hold trials {_numbers(recorded)}, not the design's first "
                          f"{len(recorded)} in order" + (f" (trial {_numbers(gone)} missing: a row deleted by hand?)"
                                                         if gone else "")
                          + "; restore the rows, or start the session over with --force (the old files are kept "
                          "as *.bak-<time>)")
    return recorded


def _numbers(values: list[int], most: int = 12) -> str:
    return ", ".join(map(str, values[:most])) + (", ..." if len(values) > most else "")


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


class SessionComplete(RecordError):
    """--resume found every trial recorded and only the sidecar's end missing: it put that right."""


@dataclass
class SessionStart:
    """A session ready to run: its files, sidecar (meta), whole trial list and the trials done. It
    holds the session's lock (:func:`session_lock`) until :meth:`close`."""

    tsv: Path
    sidecar: Path
    meta: dict
    trials: list
    done: set
    replaces: list = field(default_factory=list)  # the old session's files that --force moves aside
    participant: tuple | None = None  # (results, subject, simulated): the row a new session adds when it begins
    lock: contextlib.ExitStack = field(default_factory=contextlib.ExitStack)
    # what begin() made, for undo(): the folders, the files this start writes, the (aside, path) moves
    _made: list = field(default_factory=list, repr=False)
    _new: list = field(default_factory=list, repr=False)
    _moved: list = field(default_factory=list, repr=False)

    def begin(self) -> None:
        """Make the session's folder and move the replaced session's files to *.bak-<time>: only once
        the new session really starts, so a start refused after start_session (no display, figures
        that do not fit) leaves nothing of its own behind and the old session where --resume finds
        it. Its participant is added by :meth:`started`, once its files are written."""
        folder = self.tsv.parent
        self._made = [d for d in (folder, folder.parent, folder.parent.parent) if not d.exists()]
        folder.mkdir(parents=True, exist_ok=True)
        self._new = [p for p in (self.tsv, self.sidecar) if not p.exists() or p in self.replaces]
        suffix = dt.datetime.now().strftime("%Y%m%dT%H%M%S")
        for path in self.replaces:
            if path.exists():
                aside = path.with_name(path.name + f".bak-{suffix}")
                shutil.move(path, aside)
                self._moved.append((aside, path))
        self.replaces = []

    def started(self) -> None:
        """The session's table and sidecar are written: its participant is added (a new session)."""
        if self.participant is not None:
            add_participant(*self.participant)
            self.participant = None

    def undo(self) -> None:
        """A start whose first writes failed (a full disk): the files it made removed, the replaced
        session's moved back, the folders it made removed, so nothing says a session ran; never
        raises (what cannot be undone stays, as it was written)."""
        for path in self._new:
            with contextlib.suppress(OSError):
                path.unlink(missing_ok=True)
        for aside, path in self._moved:
            with contextlib.suppress(OSError):
                shutil.move(aside, path)
        for folder in self._made:
            with contextlib.suppress(OSError):
                folder.rmdir()

    def close(self) -> None:
        """Release the session's lock."""
        self.lock.close()


def start_session(results: Path, protocol, stim, subject: str, session: str, *, resume: bool = False,
                  force: bool = False, simulated: bool = False, long_ok: bool = False,
                  **sidecar_extra) -> SessionStart:
    """New, resumed or restarted (force) session of `subject`; the one place that decides.

    A session that exists is refused without resume or force; resume continues the recorded trial
    list if the protocol's settings and the stimulus set are the ones it started with; force keeps
    the old files as *.bak-<time>, moved by SessionStart.begin when the new session starts. A new
    session makes the results folder a BIDS dataset and adds the subject to participants.tsv.
    long_ok: run a design planned past experiment.design.LONGEST_SESSION_H (--long-session).
    sidecar_extra: further keys of a new session's sidecar. Raises RecordError saying why (Busy when
    another process is writing the same session). The returned start holds the session's lock: call
    its close() when the session ends.
    """
    results = Path(results)
    check_study(results, protocol.study.name)
    tsv, sidecar = session_paths(results, subject, session)
    lock = contextlib.ExitStack()
    try:
        lock.enter_context(session_lock(results, subject, session))
        start = _start(results, protocol, stim, subject, session, tsv, sidecar, resume, force, simulated, sidecar_extra,
                       long_ok)
    except BaseException:
        lock.close()
        raise
    start.lock = lock
    return start


def _start(results, protocol, stim, subject, session, tsv, sidecar, resume, force, simulated, sidecar_extra,
           long_ok=False):
    from stimuli.protocol import protocol_hash

    from .design import TrialSpec, check_length, session_design
    for path in (tsv, sidecar, *tsv.parents[:3]):
        if path.is_symlink():
            raise RecordError(f"{path} is a symbolic link (to {os.readlink(path)}): a session is never written through "
                              f"a link out of its results folder; put the real files in {results}")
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
        done = set(_recorded_in_order(tsv, [t.trial for t in trials]))
        if trials and done >= {t.trial for t in trials}:
            if meta.get("Status") == "running":  # its last write failed (a full disk): the sidecar put right
                end = (meta.get("Runs") or [{}])[-1].get("End") or stamp()
                end_session(meta, len(done), "completed", end)
                if meta.get("Runs"):
                    meta["Runs"][-1].update(End=end, Status="completed")
                write_json_atomic(sidecar, meta)
                raise SessionComplete(f"{tsv} holds every one of its {len(trials)} trials; its sidecar said running "
                                      "(its last write had failed) and now says completed; nothing else was changed")
            raise RecordError(f"--resume: {tsv} holds every one of its {len(trials)} trials; there is nothing to "
                              "resume and nothing was changed")
        return SessionStart(tsv, sidecar, meta, trials, done)
    missing = [m for m in protocol.stimuli.levels if m not in stim.levels]
    if missing:
        raise RecordError(f"the stimulus set {stim.path} has no stimuli at m = {missing} that the protocol asks for")
    seed, trials = session_design(protocol, stim, subject, session)
    try:
        check_length(protocol, len(trials), long_ok=long_ok)
    except ValueError as err:
        raise RecordError(str(err)) from None
    prepare_dataset(results, DatasetSource.of(protocol, stim))
    meta = session_sidecar(protocol, stim, seed, trials, simulated, **sidecar_extra)
    meta["Software"]["GitCommit"] = _git_commit()
    return SessionStart(tsv, sidecar, meta, trials, set(), [p for p in (tsv, sidecar) if p.exists()],
                        (results, subject, simulated))
