"""The one schema of the session records: the trial table's columns and the sidecars' keys.

`run_session` and `simulate` write through it (`trial_row`, `cells`), `analyze` reads and checks
through it (`check_table`), the BIDS column descriptions (task-gaitsearch_beh.json at the dataset
root, inherited by every session's table) are generated from it (`column_sidecar`), and so is the
column table in README.md (`markdown_table`).

Times are seconds of the protocol's time: a session run with `--speed N` (demos, tests) ran every
presentation and wait N times faster, and its `rt` and click times are the measured intervals times
N, with N in the `speed` column; for every session a person takes at the experiment speed = 1 and
nothing is scaled. The subject and session are not columns: they are the path's entities
(sub-<label>/ses-<label>/beh/) and participants.tsv, and stay strings.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .commands import CommandError

TASK = "gaitsearch"
BIDS_VERSION = "1.10.0"


@dataclass(frozen=True)
class Column:
    """name; kind: 'int', 'float', 'bool' (0/1), 'str', 'json'; description; units (BIDS Units);
    levels: {value: meaning} for categorical columns; nullable: 'n/a' allowed; added: the version
    that added the column (tables written before it lack it, and read it as n/a)."""

    name: str
    kind: str
    description: str
    units: str | None = None
    levels: dict = field(default_factory=dict)
    nullable: bool = False
    added: str | None = None


_BOOL = {"0": "no", "1": "yes"}

# what can change the display during a trial online (the disturbances column; the page's "display" records)
DISPLAY_CHANGES = ("resize", "zoom", "fullscreen", "hidden")

COLUMNS: tuple[Column, ...] = (
    Column("trial", "int", "trial number in the session, 1-based, practice trials first"),
    Column("block", "int", "0 for practice trials, then 1, 2, ... (a break between blocks)"),
    Column("practice", "bool", "whether the trial is a practice trial (not analysed)",
           levels={"0": "main trial", "1": "practice trial"}),
    Column("target", "str", "the target walker (its name in the stimulus set)"),
    Column("m", "float", "exaggeration level of the target in the search display: x = theta0 + (1 + m/4) alpha E "
           "(-4 the mean walk, 0 the walker, 4 twice its deviation)", units="arbitrary"),
    Column("achieved_m", "float", "the exaggeration level the target's stimulus achieved: 4 (s - 1), s how much of the "
           "walker's deviation from the mean walk its shipped clip holds (the stimulus set's manifest, 'achieved'); m "
           "where the limits and the clean-up took nothing (n/a: recorded before this column existed, or a set that "
           "does not say)", units="arbitrary", nullable=True, added="0.5.0"),
    Column("distractors", "json", "JSON list of the distractor walkers (shown as their m = 0 reconstructions)"),
    Column("positions", "json", "JSON list: the walker shown at each display position 0..n-1"),
    Column("target_position", "int", "display position of the target (index into positions)"),
    Column("rt", "float", "time from the search display's onset to the click on the target, in the protocol's "
           "time (the measured interval times speed); n/a when the search timed out", units="s", nullable=True),
    Column("correct", "bool", "whether the first click hit the target", levels={"0": "first click wrong",
                                                                             "1": "first click on the target"}),
    Column("n_clicks", "int", "clicks during the search"),
    Column("clicks", "json", "JSON list of [time, position] per click: time from the search onset in the protocol's "
           "time (s, the measured interval times speed), position null outside the figures' boxes (the space "
           "between two boxes is no figure's)"),
    Column("onset_time", "float", "search display onset on the session clock (CLOCK_MONOTONIC; online: the page's "
           "performance.now() clock, the frame's requestAnimationFrame timestamp, which starts again at each page "
           "load: the sidecar's Runs say each load's FirstTrial; simulated sessions: a clock that starts at 0)",
           units="s"),
    Column("speed", "float", "how many times faster than the protocol the trial ran (run_session --speed); 1 for "
           "every session a person takes at the experiment", units="arbitrary"),
    Column("dropped_frames", "int", "frames of this trial's displays up to its answer that took over 1.5 refresh "
           "periods"),
    Column("max_frame_interval_ms", "float", "longest frame interval of the trial", units="ms"),
    Column("timed_out", "bool", "whether the search ended at trial.search_timeout_s without a click on the target",
           levels={"0": "answered", "1": "timed out"}),
    Column("interruptions", "int", "times the trial was interrupted before its answer and shown again from its "
           "fixation: Escape, then N (go on), and a run that ended inside it (Escape then Y, or an error, and "
           "--resume; online, a reload; a display changed, see disturbances); clicks and RT are those of the showing "
           "that was answered (n/a: recorded before this column existed)", nullable=True, added="0.4.0"),
    Column("disturbances", "json", "JSON list of what changed the display during the trial before its answer, one "
           "entry per showing it ended (online: 'resize', 'zoom' (the device pixel ratio calibrated at), "
           "'fullscreen' (left), 'hidden' (the tab or window); in the lab: 'resize' (the window no longer its "
           "size), 'hidden' (iconified)); each such showing is counted in interruptions too, and each change is "
           "in the sidecar's Runs (DisplayChanges) (n/a: recorded before this column existed)", nullable=True,
           added="0.5.0"),
    Column("click_clock", "str", "how click times were taken",
           levels={"x-server": "the X server's event timestamps (XInput2 raw events)",
                   "receipt": "when the X event arrived (the server's timestamps were off the session's clock)",
                   "poll": "when glfw delivered the event to the frame loop",
                   "scheduled": "the offscreen autopilot's own click times",
                   "browser-event": "online: the browser's event timestamp (event.timeStamp, performance.now() clock)",
                   "simulated": "simulate: no display, times from the model observer"}),
    Column("frame_timing", "str", "how the trial's holds and animation were timed (n/a: recorded before this "
           "column existed)", nullable=True, added="0.2.0",
           levels={"frames": "counted in display frames (swaps locked to the vertical blank)",
                   "clock": "by the session clock (no vsync: Xvfb, offscreen)",
                   "raf": "online: locked to requestAnimationFrame, timed by the frames' timestamps",
                   "simulated": "simulate: no display"}),
    Column("simulated", "bool", "whether a model observer answered (run_session --autopilot or simulate)",
           levels={"0": "a person answered", "1": "a model observer answered"}),
    Column("level_rule", "str", "how the adaptive design chose m (n/a: a fixed design's trial, a practice trial, or "
           "recorded before this column existed)", nullable=True, added="0.6.0",
           levels={"burn_in": "the burn-in: each of design.fixed_levels once, in a shuffled order",
                   "fixed": "the share of trials kept on design.fixed_levels, in turn",
                   "adaptive": "the candidate expected to shrink the lowest point's posterior variance most, drawn "
                               "from the design.pick_among best (experiment/adaptive.py)"}),
    Column("lowest_median", "float", "the adaptive design's posterior median of the participant's lowest-RT level "
           "before this trial (n/a off the adaptive design)", units="arbitrary", nullable=True, added="0.6.0"),
    Column("lowest_lo", "float", "lower end of that posterior's 95 % interval", units="arbitrary", nullable=True,
           added="0.6.0"),
    Column("lowest_hi", "float", "upper end of that posterior's 95 % interval", units="arbitrary", nullable=True,
           added="0.6.0"),
    Column("lowest_at_edge", "float", "the share of that posterior's draws whose lowest point is at m = -4 or 4",
           nullable=True, added="0.6.0"),
    Column("level_criterion", "float", "the chosen level's expected shrink of the lowest point's posterior "
           "variance (0 on the burn-in and fixed rules)", units="arbitrary", nullable=True, added="0.6.0"),
)
ADAPTIVE_COLUMNS = ("level_rule", "lowest_median", "lowest_lo", "lowest_hi", "lowest_at_edge", "level_criterion")
NAMES: tuple[str, ...] = tuple(c.name for c in COLUMNS)
BY_NAME = {c.name: c for c in COLUMNS}

PARTICIPANT_COLUMNS = {
    "participant_id": {"Description": "participant label, sub-<label>"},
    "simulated": {"Description": "whether this participant is a model observer (run_session --autopilot or simulate)",
                  "Levels": {"0": "a person", "1": "a model observer"}},
}

# the keys of each session's own sidecar (sub-*_ses-*_task-gaitsearch_beh.json), beside the inherited
# column descriptions
SESSION_KEYS = {
    "TaskName": "the BIDS task label, gaitsearch",
    "Software": "name, version and code fingerprint of the program that wrote the session",
    "Protocol": "the protocol file's path", "ProtocolSHA256": "SHA-256 of the protocol file",
    "ProtocolSettingsSHA256": "SHA-256 of the protocol's settings", "ProtocolSettings": "the settings themselves",
    "StimulusSet": "the stimulus set's folder", "StimulusManifestSHA256": "SHA-256 of its manifest",
    "Seed": "the design seed", "SeedFrom": "how the seed was made from study, subject and session",
    "Design": "the trial list (every trial's target, level, positions, phases)",
    "Speed": "--speed of the session's first run (each row has its own speed)",
    "Autopilot": "whether run_session's autopilot answered", "Simulated": "whether a model observer answered",
    "Observer": "the model observer's parameters", "ObserverSeed": "its random seed",
    "Runs": "one entry per start or resume: times, status, display", "Status": "running, completed or aborted",
    "Online": "import_online: the export, the browser, the calibration and the result file the session came from",
    "StartTime": "first start", "EndTime": "last end", "TrialsFinished": "rows in the table",
}


class SchemaError(CommandError, ValueError):
    """A value or table does not fit the schema; the message names the column (and line)."""


def column_sidecar() -> dict:
    """The BIDS column descriptions: one top-level key per column (Description, Units, Levels)."""
    out = {}
    for c in COLUMNS:
        entry = {"Description": c.description}
        if c.units:
            entry["Units"] = c.units
        if c.levels:
            entry["Levels"] = dict(c.levels)
        out[c.name] = entry
    return out


def _cell(column: Column, value) -> str:
    import json
    if value is None:
        if not column.nullable:
            raise SchemaError(f"column {column.name}: a value is required, got None")
        return "n/a"
    if column.kind == "bool":
        return "1" if value else "0"
    if column.kind == "int":
        return str(int(value))
    if column.kind == "float":
        return f"{float(value):.6f}"
    if column.kind == "json":
        return json.dumps(value, separators=(",", ":"))
    text = str(value)
    if "\t" in text or "\n" in text:
        raise SchemaError(f"column {column.name}: a value may not contain tabs or newlines: {text!r}")
    return text


def cells(row: dict) -> list[str]:
    """A row (one value per column) as TSV cells. A key outside the schema, or a missing one, is an error."""
    extra = [k for k in row if k not in BY_NAME]
    if extra:
        raise SchemaError(f"columns {', '.join(extra)} are not in the record schema (core/trial_schema.py)")
    missing = [n for n in NAMES if n not in row]
    if missing:
        raise SchemaError(f"row lacks {', '.join(missing)}")
    return [_cell(c, row[c.name]) for c in COLUMNS]


_EXACT = 2 ** 53  # a whole number beyond this is not held exactly by a float, nor read back by analyze


def validate_row(row: dict) -> None:
    """SchemaError unless every value of a row (as JSON gives it: the online page's records) has its
    column's type exactly: whole numbers as numbers (not true/false, not text), within 2^53; numbers
    finite; true/false as booleans (not "false"); a categorical column one of its levels; JSON
    columns lists; the row's own counts agreeing (n_clicks = the clicks listed)."""
    import math
    problems = []
    for c in COLUMNS:
        if c.name not in row and c.added and c.nullable:  # a page of an earlier version did not write it
            continue
        if c.name not in row:
            problems.append(f"column {c.name} is missing")
            continue
        v = row[c.name]
        if v is None:
            if not c.nullable:
                problems.append(f"column {c.name}: a value is required, got null")
            continue
        if c.kind == "int":
            ok = isinstance(v, int) and not isinstance(v, bool) and abs(v) < _EXACT
            want = "a whole number"
        elif c.kind == "float":
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            want = "a finite number"
        elif c.kind == "bool":
            ok, want = isinstance(v, bool), "true or false"
        elif c.kind == "json":
            ok, want = isinstance(v, list), "a list"
        else:
            ok = isinstance(v, str) and (not c.levels or v in c.levels) and "\t" not in v and "\n" not in v
            want = f"one of {', '.join(c.levels)}" if c.levels else "text"
        if not ok:
            problems.append(f"column {c.name} must be {want}, got {v!r}")
    if problems:
        raise SchemaError("; ".join(problems))
    clicks = row["clicks"]
    if not all(isinstance(k, list) and len(k) == 2 and isinstance(k[0], (int, float)) and not isinstance(k[0], bool)
               and math.isfinite(k[0]) and (k[1] is None or (isinstance(k[1], int) and not isinstance(k[1], bool)))
               for k in clicks):
        raise SchemaError(f"column clicks must be [time, position or null] pairs, got {clicks!r}")
    if row["n_clicks"] != len(clicks):
        raise SchemaError(f"n_clicks {row['n_clicks']} but {len(clicks)} clicks listed")
    if not all(k in DISPLAY_CHANGES for k in row.get("disturbances") or []):
        raise SchemaError(f"column disturbances must list {', '.join(DISPLAY_CHANGES)}, got {row['disturbances']!r}")


def contradiction(row: dict) -> str | None:
    """Why a trial row (as JSON gives it) contradicts itself, or None (import_online and analyze both ask): the first
    click on a figure decides `correct`; the last click ends the trial, at `rt`; no rt exactly when the search timed
    out."""
    clicks, rt = row["clicks"], row["rt"]
    answered = [c for c in clicks if c[1] is not None]
    first_right = bool(answered) and answered[0][1] == row["target_position"]
    if row["correct"] != first_right:
        return (f"correct is {row['correct']} but the first click on a figure was {'' if first_right else 'not '}on "
                "the target")
    if (rt is None) != row["timed_out"]:
        return f"rt is {rt!r} but timed_out is {row['timed_out']}"
    early = [c for c in clicks if c[0] < 0]
    if early:
        return f"a click at {early[0][0]} s, before the search display's onset"
    if rt is not None:
        if rt < 0:
            return f"column rt must be seconds >= 0 or null, got {rt!r}"
        if not clicks or clicks[-1][1] is None or abs(clicks[-1][0] - rt) > 1e-3:
            return (f"rt {rt} is not the time of the last click, the one that ended the trial "
                    f"({clicks[-1] if clicks else 'none'})")
    return None


def trial_row(spec, *, rt: float | None, correct: bool, clicks: list, onset_time: float, speed: float,
              dropped_frames: int, max_frame_interval_ms: float, timed_out: bool, click_clock: str,
              frame_timing: str, simulated: bool, interruptions: int = 0, disturbances: tuple[str, ...] = ()) -> dict:
    """The row of one finished trial. spec: an experiment.design.TrialSpec. rt and click times are
    measured seconds; they are stored times `speed` (see the module notes)."""
    return {"trial": spec.trial, "block": spec.block, "practice": spec.practice, "target": spec.target, "m": spec.m,
            "achieved_m": spec.achieved_m, "distractors": list(spec.distractors), "positions": list(spec.positions),
            "target_position": spec.target_position, "rt": None if rt is None else float(rt) * speed,
            "correct": bool(correct), "n_clicks": len(clicks),
            "clicks": [[round(float(t) * speed, 6), p] for t, p in clicks], "onset_time": float(onset_time),
            "speed": float(speed), "dropped_frames": int(dropped_frames),
            "max_frame_interval_ms": float(max_frame_interval_ms), "timed_out": bool(timed_out),
            "interruptions": int(interruptions), "disturbances": list(disturbances), "click_clock": click_clock,
            "frame_timing": frame_timing, "simulated": bool(simulated), **_level_choice(spec.choice)}


def _level_choice(choice) -> dict:
    """The adaptive columns of a trial whose level `choice` (an experiment.adaptive.Choice, or None)
    chose."""
    if choice is None:
        return dict.fromkeys(ADAPTIVE_COLUMNS)
    return {"level_rule": choice.rule, "lowest_median": choice.lowest_median, "lowest_lo": choice.lowest_lo,
            "lowest_hi": choice.lowest_hi, "lowest_at_edge": choice.lowest_at_edge, "level_criterion": choice.criterion}


def as_recorded(value: float) -> float:
    """A float column's value as the table holds it (6 decimals): what a session read back from its
    table sees, and so what a running one must go by where it must choose as a resumed one would."""
    return float(f"{float(value):.6f}")


def check_table(df, where: str = "") -> None:
    """Check a table read as strings (pandas, dtype=str, keep_default_na=False) against the schema.
    Raises SchemaError naming the column and the file line of the first bad value. On the columns'
    numpy arrays: a pandas step per test made this two thirds of the time analyze took to load."""
    import numpy as np
    import pandas as pd
    missing = [n for n in NAMES if n not in df.columns]
    if missing:
        raise SchemaError(f"{where}missing columns {', '.join(missing)}")
    for c in COLUMNS:
        values = df[c.name].to_numpy(dtype=object)
        ok = values == "n/a" if c.nullable else np.zeros(len(values), dtype=bool)
        if c.kind in ("int", "float"):
            num = np.asarray(pd.to_numeric(np.where(ok, "", values), errors="coerce"), dtype=float)
            with np.errstate(invalid="ignore"):
                good = np.abs(num) < (_EXACT if c.kind == "int" else np.inf)
                if c.kind == "int":
                    good &= num % 1 == 0
            ok |= good
            expected = "a whole number" if c.kind == "int" else "a number"
        elif c.kind == "bool":
            ok |= (values == "0") | (values == "1")
            expected = "0 or 1"
        elif c.levels:
            ok |= np.isin(values, list(c.levels))
            expected = f"one of {', '.join(c.levels)}"
        else:
            ok |= values != ""
            expected = "a value"
        if not ok.all():
            bad = int(np.argmin(ok))
            raise SchemaError(f"{where}line {df.index[bad] + 2}: column {c.name} must be {expected}"
                              f"{' or n/a' if c.nullable else ''}, got {values[bad]!r}")


def markdown_table() -> str:
    """The columns as a Markdown table (README.md holds exactly this)."""
    lines = ["| column | type | units | meaning |", "|---|---|---|---|"]
    for c in COLUMNS:
        meaning = c.description + (" (" + "; ".join(f"`{k}`: {v}" for k, v in c.levels.items()) + ")" if c.levels
                                   and c.kind != "bool" else "")
        lines.append(f"| `{c.name}` | {c.kind}{', n/a allowed' if c.nullable else ''} | {c.units or ''} | {meaning} |")
    return "\n".join(lines)


def session_paths(results: Path, subject: str, session: str) -> tuple[Path, Path]:
    stem = f"sub-{subject}_ses-{session}_task-{TASK}_beh"
    folder = Path(results) / f"sub-{subject}" / f"ses-{session}" / "beh"
    return folder / f"{stem}.tsv", folder / f"{stem}.json"
