"""Session records as a BIDS dataset, written durably.

A results folder is a BIDS raw dataset:
- dataset_description.json (Name: the protocol's study, GeneratedBy: this software and its code
  fingerprint), README, participants.tsv + participants.json (a row per subject, kept up to date
  atomically), task-gaitsearch_beh.json (the column descriptions, inherited by every session);
- sub-<label>/ses-<label>/beh/sub-<label>_ses-<label>_task-gaitsearch_beh.tsv: one row per finished
  trial, columns in core/trial_schema.py, each row appended, flushed and fsynced before the next
  trial starts, so a crash or kill loses at most the trial in progress (a row cut short by a crash,
  no final newline, is dropped on resume); and its .json sidecar with the session's own keys.
"""
from __future__ import annotations

import contextlib
import datetime as dt
import json
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from core.atomic import fsync_dir, replace_folder, write_json
from core.provenance import git_commit, software, stamp
from core.trial_schema import NAMES, TASK, cells, session_paths

from .dataset import DatasetSource, check_study, prepare_dataset
from .locks import session_lock
from .participants import add_participant
from .record_errors import RecordError, WriteError

_LABEL = re.compile(r"^[A-Za-z0-9]+$")


def validate_label(kind: str, label: str) -> str:
    """BIDS labels are letters and digits only (here at most 64 of them)."""
    if not _LABEL.fullmatch(label or "") or len(label) > 64:
        raise RecordError(f"{kind} label {label!r} must be 1-64 letters and digits only (BIDS), e.g. 03")
    return label


def session_sidecar(protocol, stim, seed: int, trials: list, *, simulated: bool, **extra) -> dict:
    """A session's own sidecar (keys: experiment/schema.SESSION_KEYS), for run_session and simulate."""
    from stimuli.protocol import protocol_hash
    return {"TaskName": TASK, "Software": software(), "Protocol": protocol.path, "ProtocolSHA256": protocol.sha256,
            "ProtocolSettingsSHA256": protocol_hash(protocol), "ProtocolSettings": protocol.content(),
            "StimulusSet": str(stim.path), "StimulusManifestSHA256": stim.manifest_sha256(),
            "Seed": seed, "SeedFrom": "SHA-256 of '<study>/sub-<subject>/ses-<session>', first 63 bits",
            "Design": _design(protocol, seed, trials), "Simulated": bool(simulated), **extra}


def _design(protocol, seed: int, trials: list) -> dict:
    """The sidecar's Design of a protocol's session: the trials as planned and, for the adaptive
    design, what chooses their levels."""
    from .design import adaptive_settings
    return design_entry(trials, seed, adaptive_settings(protocol) if protocol.design.kind == "adaptive" else None)


def design_entry(trials: list, seed: int, settings=None) -> dict:
    """The sidecar's Design: the trials as planned and, with the adaptive design's `settings`
    (experiment.adaptive.AdaptiveSettings; None: the fixed design), what chooses their levels."""
    if settings is None:
        return {"Kind": "fixed", "Trials": [t.as_dict() for t in trials]}
    from .adaptive import ALGORITHM, VERSION
    return {"Kind": "adaptive", "Trials": [t.as_dict() for t in trials],
            "Adaptive": {"Algorithm": ALGORITHM, "Version": VERSION, "Settings": settings.as_dict(),
                         "Seed": seed & 0xFFFFFFFF, "SeedFrom": "the session's Seed, its low 32 bits",
                         "Model": "ln RT = quartic in m/4 + trial/100 + normal error; Normal-Inverse-Gamma "
                                  "posterior; next m the candidate expected to shrink the lowest point's posterior "
                                  "variance most (experiment/adaptive.py)"}}


def run_entry(start: str | None, display: dict, status: str = "running", end: str | None = None,
              *, first_trial: int | None = None, in_progress: int | None = None,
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


def write_session(results: Path, subject: str, session: str, rows: list[dict], *, meta: dict) -> None:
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
        write_json(tmp / sidecar.name, meta)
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
    """The TSV of one session, opened for appending finished trials (columns: core/trial_schema.py).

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


def recorded_levels(path: Path) -> list[tuple[float, float | None]]:
    """(m, rt s or None) of each main trial a session's table holds, in trial order: the history an
    adaptive session's levels are chosen from."""
    lines = Path(path).read_text().split("\n")
    header = lines[0].split("\t")
    at = {name: header.index(name) for name in ("trial", "practice", "m", "rt")}
    rows = [line.split("\t") for line in lines[1:-1]]
    rows = sorted((r for r in rows if len(r) == len(header) and r[at["practice"]] == "0"),
                  key=lambda r: int(r[at["trial"]]))
    return [(float(r[at["m"]]), None if r[at["rt"]] == "n/a" else float(r[at["rt"]])) for r in rows]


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


@dataclass(frozen=True)
class StartMode:
    """How a session starts (run_session's options). resume: continue the recorded trial list; force: start
    over, the old files kept as *.bak-<time>; simulated: a model observer answers; long_ok: run a design
    planned past experiment.design.LONGEST_SESSION_H (--long-session)."""

    resume: bool = False
    force: bool = False
    simulated: bool = False
    long_ok: bool = False


def start_session(results: Path, protocol, stim, subject: str, *, session: str, mode: StartMode = StartMode(),
                  sidecar_extra: dict | None = None) -> SessionStart:
    """New, resumed or restarted (force) session of `subject`; the one place that decides.

    A session that exists is refused without mode.resume or mode.force; resume continues the recorded
    trial list if the protocol's settings and the stimulus set are the ones it started with; force keeps
    the old files as *.bak-<time>, moved by SessionStart.begin when the new session starts. A new
    session makes the results folder a BIDS dataset and adds the subject to participants.tsv.
    sidecar_extra: further keys of a new session's sidecar. Raises RecordError saying why (Busy when
    another process is writing the same session). The returned start holds the session's lock: call
    its close() when the session ends.
    """
    results = Path(results)
    check_study(results, protocol.study.name)
    lock = contextlib.ExitStack()
    try:
        lock.enter_context(session_lock(results, subject, session))
        start = _start(results, protocol, stim, subject, session=session, mode=mode,
                       sidecar_extra=dict(sidecar_extra or {}))
    except BaseException:
        lock.close()
        raise
    start.lock = lock
    return start


def _start(results, protocol, stim, subject, *, session: str, mode: StartMode, sidecar_extra: dict):
    from stimuli.protocol import protocol_hash

    from .design import TrialSpec, check_length, session_design
    tsv, sidecar = session_paths(results, subject, session)
    for path in (tsv, sidecar, *tsv.parents[:3]):
        if path.is_symlink():
            raise RecordError(f"{path} is a symbolic link (to {os.readlink(path)}): a session is never written through "
                              f"a link out of its results folder; put the real files in {results}")
    if tsv.exists() and not (mode.resume or mode.force):
        raise RecordError(f"{tsv} exists: pass --resume to continue that session, or --force to start over "
                          "(the old files are kept as *.bak-<time>)")
    if mode.resume:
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
                                            ("the stimulus set differs", manifest == stim.manifest_sha256()))
                                            if not same]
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
                write_json(sidecar, meta)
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
        check_length(protocol, len(trials), long_ok=mode.long_ok)
    except ValueError as err:
        raise RecordError(str(err)) from None
    prepare_dataset(results, DatasetSource.of(protocol, stim))
    meta = session_sidecar(protocol, stim, seed, trials, simulated=mode.simulated, **sidecar_extra)
    meta["Software"]["GitCommit"] = git_commit()
    return SessionStart(tsv, sidecar, meta, trials, set(), [p for p in (tsv, sidecar) if p.exists()],
                        (results, subject, mode.simulated))
