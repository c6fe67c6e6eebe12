"""`import_online`: an online study's results into the BIDS records run_session writes.

    import_online RESULTS... --export DIR [--results DIR]

RESULTS are the page's own downloads (gait-sub-*_ses-*.jsonl), JATOS result files (the data of a
study result: the same JSON lines, appended one per trial) or JATOS archives (.jrzip / .zip, every
data.txt inside). Each line is {body, prev, hash}: the hash chain (experiment/online/web/experiment.js)
must hold, the session must come from this export (export_id), and every trial row must be the
trial the export planned for that subject and session (target, level, positions, phases). A session
that fails any check is refused by name, line and reason, and nothing is written for it; the other
sessions of the same files are imported. In a JATOS archive a session must have been recorded for
the study result whose folder holds it (and the worker metadata.json gives that result).

Every value is checked as analyze reads it (core/trial_schema.py: validate_row, then check_table on
the table it makes), and each row against itself (the first click on a figure decides `correct`, the
last click is at `rt`). A session is written once and whole (experiment/records.py: write_session,
table and sidecar, with Online = where it came from), under its lock, in sub-<subject>/ses-<session>/beh/. A session
already imported with the same trials is left as it is; one with other trials is refused (nothing
already imported is changed). A session reloaded on a static host continues its chain with a
"resume" record and gets one entry in Runs per start or reload. A participant who stopped early is kept, marked
incomplete (Status "incomplete", TrialsFinished) and so reported by analyze.
"""
from __future__ import annotations

import argparse
import io
import json
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

from core.commands import CommandError, handle_signals, interrupted, report
from core.provenance import stamp
from core.trial_schema import (
    COLUMNS,
    NAMES,
    SchemaError,
    check_table,
    contradiction,
    session_paths,
    validate_row,
)
from stimuli.protocol import PLATFORM_IDS

from ..adaptive import AdaptiveSettings
from ..dataset import DatasetSource, check_study, prepare_dataset
from ..design import LevelChooser, TrialSpec
from ..locks import session_lock
from ..participants import add_participant
from ..record_errors import RecordError
from ..records import design_entry, end_session, run_entry, table_text, validate_label, write_session
from .export import FORMAT
from .result_files import (
    OnlineImportError,
    OnlineSession,
    how_received,
    jatos_workers,
    parse,
    result_texts,
    same_records,
)

# the row's fields that the plan fixes; the rest are the participant's answers and the timing
PLANNED = ("trial", "block", "practice", "target", "m", "distractors", "positions", "target_position")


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
        if study.get("format") != FORMAT:
            raise OnlineImportError(f"{folder}: an export of format {study.get('format')!r}, made by another version; "
                                    f"this version reads {FORMAT!r}: import its results with the version "
                                    f"that exported it")
        return cls(folder, study, designs)


def check(session: OnlineSession, export: Export) -> list[TrialSpec]:
    """The planned trials of a recorded session, after checking that it is the export's and that its
    rows are the planned trials. Raises OnlineImportError naming the file and what differs."""
    simulated = _checked_start(session, export)
    plan = export.designs["sessions"].get(session.key)
    if plan is None:
        raise OnlineImportError(f"{session.source}: the export planned no session {session.key}")
    specs = [TrialSpec.from_dict(t) for t in plan]
    by_number = {t["trial"]: t for t in plan}
    seen = set()
    adaptive = export.study.get("adaptive")
    for k, row in enumerate(session.rows):
        _check_row(session, k, row, by_number, seen=seen, simulated=simulated, adaptive=adaptive)
    if adaptive:
        _check_choices(session, AdaptiveSettings.from_dict(adaptive["settings"]), export.designs["seeds"][session.key])
    where = session.source
    try:  # what analyze will read, checked as analyze checks it
        import pandas as pd
        check_table(pd.read_csv(io.StringIO(table_text(session.rows)), sep="\t", dtype=str, keep_default_na=False))
    except SchemaError as err:
        raise OnlineImportError(f"{where}: {err}") from None
    if export.study.get("testing") and not simulated:
        raise OnlineImportError(f"{where}: a session that says it is a person's, from an export made for testing "
                                "(export_online --testing or --autopilot), whose every session is simulated; refused")
    return specs




def _checked_start(session: OnlineSession, export: Export) -> bool:
    """The session's start record checked against the export; whether it says a model observer answered."""
    s, where = session.start, session.source
    if s.get("export_id") != export.study["export_id"]:
        raise OnlineImportError(f"{where}: recorded with another export (export_id {str(s.get('export_id'))[:12]}, "
                           f"this one {export.study['export_id'][:12]}): another protocol, stimulus set or trial list")
    try:
        validate_label("subject", str(s.get("subject")))
        validate_label("session", str(s.get("session")))
    except RecordError as err:
        raise OnlineImportError(f"{where}: {err}") from None
    if not isinstance(s.get("simulated", False), bool):
        raise OnlineImportError(f"{where}: simulated must be true or false, got {s.get('simulated')!r}")
    simulated = s.get("simulated") is True
    speed = s.get("speed", 1)
    if not simulated and speed != 1:  # a link with speed=: every hold shortened, every time scaled
        raise OnlineImportError(f"{where}: a person's session recorded at speed {speed!r}: its times are not a "
                                "person's (speed is for the model observer's demos); refused")
    return simulated


def _check_row(session: OnlineSession, k: int, row, by_number: dict, *, seen: set, simulated: bool,
               adaptive: dict | None) -> None:
    """Trial record k checked as analyze reads it and against the planned trial (`seen` the trials before it)."""
    where = session.row_sources[k] if k < len(session.row_sources) else session.source  # the row's own line
    if isinstance(row, dict):  # a page of an earlier version wrote no column added since
        for c in ADDED:
            row.setdefault(c, None)
    if not isinstance(row, dict) or set(row) != set(NAMES):
        raise OnlineImportError(f"{where}: trial record {k + 1} does not have the record schema's columns")
    try:
        validate_row(row)  # the types first: a list or text where a number belongs is named, never a traceback
    except SchemaError as err:
        raise OnlineImportError(f"{where}: trial record {k + 1}: {err}") from None
    want = by_number.get(row["trial"])
    if want is None or row["trial"] in seen:
        raise OnlineImportError(f"{where}: trial {row['trial']} was not planned, or appears twice")
    if seen and row["trial"] < max(seen):
        raise OnlineImportError(f"{where}: trial {row['trial']} comes after trial {max(seen)}: the page records "
                                "trials in their planned order")
    if row["simulated"] is not None and bool(row["simulated"]) != simulated:
        raise OnlineImportError(f"{where}: trial {row['trial']} says simulated = {row['simulated']} but the "
                                f"session's start says {'a model observer' if simulated else 'a person'}")
    seen.add(row["trial"])
    chosen = want["m"] is None  # the adaptive design: the page chose the level (checked by _check_choices)
    # the export says what each stimulus achieved: the plan, or for a chosen level the adaptive table
    row["achieved_m"] = _achieved_at(row, adaptive, where) if chosen else want.get("achieved_m")
    try:
        bad = [f for f in PLANNED if (row[f] != want[f] if f != "m" else not chosen and
                                      abs(float(row[f]) - want[f]) > 1e-9)]
    except (TypeError, ValueError):
        bad = ["m"]
    if bad:
        raise OnlineImportError(f"{where}: trial {row['trial']} differs from the planned trial in {', '.join(bad)}")
    why = contradiction(row)
    if why:
        raise OnlineImportError(f"{where}: trial {row['trial']}: {why}")


ADDED = tuple(c.name for c in COLUMNS if c.added and c.nullable)


def _achieved_at(row: dict, adaptive: dict, where: str) -> float | None:
    """What the target's stimulus at the row's chosen level achieved (study.json's adaptive table);
    OnlineImportError where the level is none of the candidates."""
    levels = adaptive["settings"]["levels"]
    m = row["m"]
    if isinstance(m, bool) or not isinstance(m, (int, float)) or float(m) not in levels:
        raise OnlineImportError(f"{where}: trial {row['trial']}: m = {m!r} is none of the adaptive design's candidate "
                                "levels")
    return adaptive["achieved"][row["target"]][levels.index(float(m))]


def _check_choices(session: OnlineSession, settings: AdaptiveSettings, seed: int) -> None:
    """Each level the page chose is the one the lab's chooser (experiment/adaptive.py) chooses from
    the rows before it and the session's seed, by the same rule: OnlineImportError naming the first
    trial where it is not (another page, or rows edited)."""
    chooser = LevelChooser(settings, seed, {})
    for k, row in enumerate(session.rows):
        if not row["practice"]:
            c = chooser.next_choice()
            if (c.m, c.rule) != (float(row["m"]), row["level_rule"]):
                where = session.row_sources[k] if k < len(session.row_sources) else session.source
                raise OnlineImportError(f"{where}: trial {row['trial']}: the page chose m = {row['m']} "
                                        f"({row['level_rule']}) where the lab's chooser (experiment/adaptive.py) "
                                        f"chooses m = {c.m:g} ({c.rule}) from the rows before it; refused (another "
                                        "page's algorithm, or rows edited)")
        chooser.add(row)


def write(session: OnlineSession, export: Export, results: Path) -> str:
    """Write one checked session, whole, under its lock; returns 'imported', 'unchanged' (already
    imported) or raises. A session this export's import left incomplete, or a table an interrupted
    import left without its sidecar, holding the first of these trials, is completed (:func:`_continues`)."""
    specs = check(session, export)
    s = session.start
    subject, ses = str(s["subject"]), str(s["session"])
    tsv, sidecar = session_paths(results, subject, ses)
    text = table_text(session.rows)
    check_study(results, export.study["study"])
    with session_lock(results, subject, ses):
        _same_person(session, results, subject)
        if tsv.exists():
            old = tsv.read_text()
            if old == text and sidecar.exists():
                return "unchanged"
            if not _continues(old, text, sidecar, export):
                raise OnlineImportError(f"{session.source}: {tsv} already holds other trials of "
                                        f"sub-{subject} ses-{ses}; "
                                        "nothing was changed (an imported session is never overwritten)")
        study = export.study
        prepare_dataset(results, DatasetSource(study["study"], study["task"]["strings"]["instructions"],
                                               study["stimulus_set"]["path"], study["stimulus_set"]["manifest_sha256"]))
        simulated = s.get("simulated") is True
        write_session(results, subject, ses, session.rows, meta=_sidecar(session, export, specs, simulated))
        add_participant(results, subject, simulated)
    if len(session.rows) == len(specs):
        return "imported"
    return "imported (incomplete" + (f"; the file was cut off in {session.cut}, the lines before it kept)"
                                     if session.cut else ")")


def _who(recruitment) -> tuple[str, str] | None:
    """(platform, the participant's own ID) from a start record's or sidecar's recruitment, or None."""
    if not isinstance(recruitment, dict) or not isinstance(recruitment.get("ids"), dict):
        return None
    own = PLATFORM_IDS.get(recruitment.get("platform"), ())
    return (recruitment["platform"],
            str(recruitment["ids"].get(own[0]))) if own and own[0] in recruitment["ids"] else None


def _same_person(session: OnlineSession, results: Path, subject: str) -> None:
    """Refuse a session whose platform ID is not the one the subject's other imported sessions carry:
    a label is one participant's, whichever file is imported first (a participant who used another's
    link, or two platform accounts given one label)."""
    who = _who(session.start.get("recruitment"))
    if who is None:
        return
    for sidecar in sorted((Path(results) / f"sub-{subject}").glob("ses-*/beh/*_beh.json")):
        try:
            theirs = _who((json.loads(sidecar.read_text()).get("Online") or {}).get("Recruitment"))
        except (OSError, ValueError):
            continue
        if theirs is not None and theirs != who:
            raise OnlineImportError(f"{session.source}: sub-{subject} is already another participant's: {sidecar} was "
                                    f"recorded for {theirs[0]} ID {theirs[1]}, this session for {who[1]}; nothing was "
                                    "changed (one label is one person: import it under the label its ID was given)")


def _continues(old: str, text: str, sidecar: Path, export: Export) -> bool:
    """Whether a session's table `text` may replace the `old` one: it holds the old trials and more,
    and the old is a session this export's import left incomplete (a result file copied before the
    participant finished, then the whole one) or a table an interrupted import of an earlier version
    left without its sidecar."""
    if not (text.startswith(old) and old.count("\n") >= 1):
        return False
    if not sidecar.exists():
        return True
    if len(text) == len(old):
        return False
    try:
        meta = json.loads(sidecar.read_text())
    except (OSError, ValueError):
        return False
    return (isinstance(meta, dict) and meta.get("Status") == "incomplete"
            and (meta.get("Online") or {}).get("ExportId") == export.study["export_id"])


def _sidecar(session: OnlineSession, export: Export, specs: list[TrialSpec], simulated: bool) -> dict:
    s, study = session.start, export.study
    finished = len(session.rows)
    status = session.end.get("status") if session.end else None
    meta = dict(study["sidecar"])
    runs = [s] + session.resumes  # one run per start or reload, as run_session has one per --resume
    # each run's first trial (the first planned one not recorded before it, as run_session's) and its
    # end (the next run's start, or the session's end)
    first = []
    for at in [0] + session.resumed_at:
        done = {r["trial"] for r in session.rows[:at]}
        first.append(next((t.trial for t in specs if t.trial not in done), None))
    ends = [r.get("started") for r in session.resumes] + [(session.end or {}).get("ended")]
    meta.update(
        Seed=export.designs["seeds"][session.key],
        Design=design_entry(specs, export.designs["seeds"][session.key], AdaptiveSettings.from_dict(
            study["adaptive"]["settings"]) if study.get("adaptive") else None),
        Simulated=simulated,
        Speed=s.get("speed"), Autopilot=simulated,
        **({"Observer": s.get("observer"), "ObserverSeed": export.designs["seeds"][session.key]} if simulated else {}),
        Online={"Export": str(export.path), "ExportId": study["export_id"], "ResultFile": session.source,
                "ImportedAt": stamp(), "UserAgent": s.get("user_agent"), "Jatos": s.get("jatos"),
                "Calibration": s.get("calibration"), "PxPerCm": s.get("px_per_cm"), "CutOffAt": session.cut,
                "FrameIntervalsMs": session.frame_intervals,
                # who the participant is on the recruiting platform, and on JATOS (README: strip before sharing)
                "Recruitment": s.get("recruitment"), "LabelFrom": s.get("label_from", "link"),
                "JatosIds": s.get("jatos_ids"), "Received": session.received,
                # rows of a study result the participant left that their return ran again (not in the table)
                **({"Superseded": session.superseded} if session.superseded else {})},
        Runs=[run_entry(r.get("started"), {"Mode": "browser", "Resolution": r.get("window_px"),
                                           "ScreenPx": r.get("screen_px"),
                                           "DevicePixelRatio": r.get("device_pixel_ratio"),
                                           "MeasuredRefreshHz": r.get("refresh_hz"), "PixelsPerDegree": r.get("ppd"),
                                           "PxPerCm": r.get("px_per_cm"), "FigureScale": 1.0,
                                           "FullScreen": _fullscreen(r, [f for run, f in session.fullscreen
                                                                         if run == k])},
                        "resumed" if k + 1 < len(runs) else (status or "cut off"), end=ends[k], first_trial=first[k],
                        display_changes=[_display_change(d) for run, d in session.displays if run == k])
              for k, r in enumerate(runs)],
        StartTime=s.get("started"))
    return end_session(meta, finished, "incomplete", (session.end or {}).get("ended"))


def _fullscreen(start: dict, changes: list[dict]) -> dict:
    """A run's FullScreen entry: in full screen when it began (the start or resume record), whether
    the browser refused it, and each change after (the page's "fullscreen" records)."""
    return {"AtStart": start.get("fullscreen"), "Refused": bool(start.get("fullscreen_refused"))
            or any(c.get("refused") for c in changes),
            "Changes": [{"On": c.get("on"), "Refused": c.get("refused"), "WindowPx": c.get("window_px"),
                         "At": c.get("at")}
                        for c in changes]}


def _display_change(record: dict) -> dict:
    """A sidecar's DisplayChanges entry from the page's "display" record."""
    return {"Trial": record.get("trial"), "Kinds": record.get("kinds"), "WindowPx": record.get("window_px"),
            "DevicePixelRatio": record.get("device_pixel_ratio"), "Visibility": record.get("visibility"),
            "At": record.get("at")}


def import_files(paths: list[Path], export: Export, results: Path) -> list[tuple[str, str]]:
    """(source, outcome) for every session in `paths`, for every result text that holds none
    (empty), and for every one refused ("refused: " and why, naming the file and line). Each session
    stands alone: one refused (a broken chain, another export, a clash with another session of its
    subject, a JATOS study result it was not recorded for) leaves the results as they were for it,
    and the others are imported."""
    sessions: list[OnlineSession] = []
    parts: list[OnlineSession] = []  # study results that continue another's chain
    outcomes: list[tuple[str, str]] = []
    for path in paths:
        try:
            texts = result_texts(Path(path))
        except (OSError, UnicodeDecodeError, zipfile.BadZipFile) as err:
            outcomes.append((str(path), f"refused: {path}: cannot be read ({err})"))
            continue
        except OnlineImportError as err:
            outcomes.append((str(path), f"refused: {err}"))
            continue
        workers = jatos_workers(Path(path))
        for name, text, member in texts:
            try:
                found = parse(name, text)
            except OnlineImportError as err:
                outcomes.append((name, f"refused: {err}"))
                continue
            if not found:  # JATOS's data.txt of a participant who opened the link and left: said, not an error
                outcomes.append((name, "empty (no records)"))
            for session in found:
                try:
                    if session.continues is None:
                        check(session, export)
                    session.received = how_received(session, member, workers)
                except OnlineImportError as err:
                    outcomes.append((session.source, f"refused: {err}"))
                    continue
                (parts if session.continues is not None else sessions).append(session)
    _join(sessions, parts, export, outcomes)
    # the same session twice over (an archive holding a result twice, a file given twice): imported once
    unique: list[OnlineSession] = []
    for s in sessions:
        if not any(same_records(s, u) for u in unique):
            unique.append(s)
    keys = [s.key for s in unique]
    for s in unique:
        if keys.count(s.key) > 1:  # two different sessions of one subject: that subject alone is refused
            others = ", ".join(o.source for o in unique if o.key == s.key and o is not s)
            outcomes.append((s.source, f"refused: {s.source}: another session of {s.key} is in this import "
                                       f"({others}); nothing of {s.key} was imported: import one of them"))
    for s in (s for s in unique if keys.count(s.key) == 1):
        try:
            outcomes.append((s.source, f"{write(s, export, Path(results))}: {_said(s, export, Path(results))}"))
        except OnlineImportError as err:
            outcomes.append((s.source, f"refused: {err}"))
    return outcomes


def _said(session: OnlineSession, export: Export, results: Path) -> str:
    """Whose session it is, how many of its trials, and where it went: what the experimenter checks."""
    subject, ses = str(session.start["subject"]), str(session.start["session"])
    planned = len(export.designs["sessions"].get(session.key) or [])
    status = "completed" if session.end is not None and len(session.rows) == planned else "incomplete"
    tsv, _ = session_paths(results, subject, ses)
    return f"sub-{subject} ses-{ses}, {len(session.rows)} of {planned} trials, {status}, in {tsv}"


def _join(sessions: list[OnlineSession], parts: list[OnlineSession], export: Export,
          outcomes: list[tuple[str, str]]) -> None:
    """Each part that continues a session's chain (a participant who came back in another JATOS
    study result) appended to the session whose last line it follows, and the whole checked again; a
    part whose earlier records are not in this import, or that is not the same session, is refused."""
    waiting = list(parts)
    while waiting:
        part = waiting.pop(0)
        base = next((s for s in sessions if s.tail == part.continues), None) or \
            next((s for s in sessions if part.continues in s.marks), None)
        if base is None:
            if any(p.tail == part.continues for p in waiting):  # it follows a part not joined yet
                waiting.append(part)
                continue
            outcomes.append((part.source, f"refused: {part.source}: continues a session whose earlier records are not "
                                          "in this import (import the participant's earlier study result with it)"))
            continue
        if any(part.start.get(k) != base.start.get(k) for k in ("export_id", "subject", "session")):
            outcomes.append((part.source,
                             f"refused: {part.source}: continues {base.source} but is not the same session"))
            continue
        base.join(part)
        try:
            check(base, export)
        except OnlineImportError as err:
            sessions.remove(base)
            outcomes.append((base.source, f"refused: {err} (with {part.source}, which continues it)"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="import_online", description="Import online results as BIDS session records.")
    ap.add_argument("files", nargs="+",
                    help="result files: the page's .jsonl downloads, JATOS data or .jrzip/.zip archives")
    ap.add_argument("--export", required=True, help="the export_online folder the study ran from")
    ap.add_argument("--results", default="results", help="results folder (default ./results)")
    args = ap.parse_args(argv)
    handle_signals()
    try:
        outcomes = import_files([Path(f) for f in args.files], Export.open(args.export), Path(args.results))
    except KeyboardInterrupt as err:
        return interrupted(err, "the sessions imported before it are whole; nothing is half written; run it again to "
                                "import the rest")
    except (CommandError, OSError) as err:
        return report(err, where=args.results)
    refused = [outcome.removeprefix("refused: ") for _, outcome in outcomes if outcome.startswith("refused: ")]
    for source, outcome in outcomes:
        if not outcome.startswith("refused: "):
            what, _, said = outcome.partition(": sub-")
            print(f"{what}: {source}" + (f" -> sub-{said}" if said else ""))
    for why in refused:
        print(f"error: {why}", file=sys.stderr)
    if refused:
        print(f"{len(refused)} refused (nothing of those written), {len(outcomes) - len(refused)} imported or "
              "unchanged or empty", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
