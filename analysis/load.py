"""Reading session files: find every session TSV under a folder, validate it, collect the trials.

Current records (experiment/records.py) are a BIDS dataset: sub-<label>/ses-<label>/beh/*_beh.tsv
with the columns of core/trial_schema.py; the subject and session come from the path and stay
strings ("01" is "01"); `rt` is already in the protocol's time. Records of the earlier layout (no
beh/ folder, `subject` and `session` columns, RTs of a `--speed N` session stored N times too
short with the speed only in the sidecar) are still read, with a note that says so.

A file that cannot be read as a session (missing columns, wrong values) is reported by name and
line and left out; the other files are read. A last row cut short by a crash is left out with a
note, as `run_session --resume` does. A session that ended early
(aborted) but whose rows are whole is read, and reported as incomplete.
"""
from __future__ import annotations

import hashlib
import io
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from core.commands import CommandError
from core.trial_schema import BY_NAME, COLUMNS, SchemaError, check_table, contradiction

LEGACY_REQUIRED = ["subject", "session", "trial", "block", "practice", "target", "m", "distractors", "positions",
                   "target_position", "rt", "correct", "n_clicks", "clicks", "onset_time", "dropped_frames"]
PATTERN = "*_task-gaitsearch_beh.tsv"


@dataclass
class Loaded:
    trials: pd.DataFrame
    files: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (file, why)
    notes: list[str] = field(default_factory=list)


class SessionFileError(CommandError, ValueError):
    pass


def _typed(df: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    """Schema columns from strings to their types (already checked)."""
    out = df.copy()
    for name in columns:
        c = BY_NAME.get(name)
        if c is None:
            continue
        if c.kind == "int" and c.nullable:  # n/a (a table written before the column existed) stays missing
            out[name] = pd.to_numeric(out[name].replace("n/a", np.nan), errors="coerce").astype("Int64")
        elif c.kind == "int":
            out[name] = pd.to_numeric(out[name]).astype(int)
        elif c.kind == "float":
            out[name] = pd.to_numeric(out[name].replace("n/a", np.nan), errors="coerce").astype(float)
        elif c.kind == "bool":
            out[name] = out[name] == "1"
    return out


def _check_legacy(df: pd.DataFrame) -> pd.DataFrame:
    missing = [c for c in LEGACY_REQUIRED if c not in df.columns]
    if missing:
        raise SessionFileError(f"missing columns {', '.join(missing)}")
    for col, kind in (("trial", "int"), ("block", "int"), ("target_position", "int"), ("n_clicks", "int"),
                      ("dropped_frames", "int"), ("m", "float"), ("onset_time", "float")):
        vals = pd.to_numeric(df[col], errors="coerce")
        bad = vals.isna() | ((vals % 1 != 0) if kind == "int" else False)
        if bad.any():
            k = df.index[bad][0]
            raise SessionFileError(f"line {k + 2}: column {col} must be a {'whole ' if kind == 'int' else ''}number, "
                                   f"got {df[col][k]!r}")
    rt = pd.to_numeric(df["rt"].replace("n/a", np.nan), errors="coerce")
    bad = (rt.isna() & (df["rt"] != "n/a")) | (rt < 0) | np.isinf(rt)
    if bad.any():
        k = df.index[bad][0]
        raise SessionFileError(f"line {k + 2}: column rt must be seconds >= 0 or n/a, got {df['rt'][k]!r}")
    for col in ("practice", "correct"):
        if not df[col].isin(["0", "1"]).all():
            k = df.index[~df[col].isin(["0", "1"])][0]
            raise SessionFileError(f"line {k + 2}: column {col} must be 0 or 1, got {df[col][k]!r}")
    out = _typed(df, [c for c in LEGACY_REQUIRED if c not in ("subject", "session")]
                 + [c for c in ("timed_out", "simulated") if c in df.columns])
    if "simulated" not in df.columns:
        out["simulated"] = False
    if "timed_out" not in df.columns:  # tables before the column: a search without an RT timed out
        out["timed_out"] = out["rt"].isna()
    return out


def _check_rows(trials: pd.DataFrame) -> None:
    """The row checks import_online runs (:func:`core.trial_schema.contradiction`: `correct` against
    the first click, `rt` against `timed_out` and the last click); SessionFileError naming the line."""
    for k, row in enumerate(trials[["clicks", "rt", "timed_out", "correct",
                                    "target_position"]].itertuples(index=False)):
        try:
            clicks = json.loads(row.clicks)
        except ValueError:
            raise SessionFileError(f"line {k + 2}: column clicks must be a JSON list, got {row.clicks!r}") from None
        why = contradiction({"clicks": clicks, "rt": None if pd.isna(row.rt) else float(row.rt),
                             "timed_out": bool(row.timed_out), "correct": bool(row.correct),
                             "target_position": int(row.target_position)})
        if why:
            raise SessionFileError(f"line {k + 2}: {why} (the row contradicts itself: edited by hand?)")


def _sidecar(path: Path) -> tuple[dict | None, str | None]:
    sidecar = path.with_suffix(".json")
    if not sidecar.exists():
        return None, None
    try:
        return json.loads(sidecar.read_text()), None
    except json.JSONDecodeError as err:
        return None, (f"{path.name}: its JSON sidecar could not be read ({sidecar.name}:{err.lineno}: {err.msg}); "
                      "the table is read without it")
    except OSError as err:
        return None, f"{path.name}: its JSON sidecar could not be read ({err.strerror or err})"


def read_session(path: Path) -> tuple[pd.DataFrame, str | None]:
    """One session's trials (with string `subject` and `session`), and a note when the session is
    incomplete or of the earlier layout, or had blank lines (left out, named). Raises
    SessionFileError naming the line of the file."""
    path = Path(path)
    raw = path.read_bytes()
    lines = raw.split(b"\n")
    blank = [k for k, line in enumerate(lines[:-1], start=1) if not line.strip()]
    if not blank:
        return _read_session(path, raw)
    kept = [k for k in range(1, len(lines) + 1) if k not in blank]  # the file's line of each line read
    try:
        out, note = _read_session(path, b"\n".join(line for k, line in enumerate(lines, start=1) if k not in blank))
    except SessionFileError as err:  # its lines, as the file numbers them
        raise SessionFileError(re.sub(r"line (\d+)", lambda m: f"line {kept[int(m.group(1)) - 1]}", str(err))) from None
    said = f"{path.name}: blank line{'s' if len(blank) > 1 else ''} {', '.join(map(str, blank))} left out"
    return out, "; ".join(n for n in (note, said) if n)


def _read_session(path: Path, raw: bytes) -> tuple[pd.DataFrame, str | None]:
    df, notes = _table(path, raw)
    meta, note = _sidecar(path)
    if note:
        notes.append(note)
    elif meta is None:
        notes.append(f"{path.name}: no JSON sidecar, so whether the session is complete is unknown "
                     "(a run killed before it wrote one?)")
    out = _checked(path, df, notes) if path.parent.name == "beh" else _legacy(path, df, meta, notes)
    if out["trial"].duplicated().any():
        raise SessionFileError(f"trial {int(out['trial'][out['trial'].duplicated()].iloc[0])} appears twice")
    if meta:
        planned = len(meta.get("Design", {}).get("Trials", []))
        if planned and len(out) < planned:
            notes.insert(0,
                f"{path.name}: incomplete session ({len(out)} of {planned} trials, status {meta.get('Status')})")
        if meta.get("Simulated", meta.get("simulated")):  # the earlier layout's key was lower case
            out["simulated"] = True
    speeds = sorted(set(out["speed"])) if "speed" in out.columns else []
    if any(v != 1.0 for v in speeds):
        notes.append(f"{path.name}: run at --speed {', '.join(f'{v:g}' for v in speeds)} (RTs stored in the "
                     f"protocol's time)")
    out["origin"] = origin(meta)
    out["file"] = str(path)
    return out, "; ".join(notes) or None




def _table(path: Path, raw: bytes) -> tuple[pd.DataFrame, list[str]]:
    """The session table's cells as text, its whole rows only; and the notes on it."""
    if not raw.strip():
        raise SessionFileError("empty file")
    notes = []
    if not raw.endswith(b"\n"):
        # what --resume does too: the trial being written when the session stopped is not a trial
        raw = raw[: raw.rfind(b"\n") + 1]
        notes.append(f"{path.name}: its last row was cut short (interrupted while writing) and is left out")
        if not raw.strip():
            raise SessionFileError("no complete row (the header itself is cut short)")
    lines = raw.decode("utf-8", errors="replace").split("\n")[:-1]
    header = lines[0].split("\t")
    for k, line in enumerate(lines[1:], start=2):
        if len(line.split("\t")) != len(header):
            raise SessionFileError(f"line {k}: expected {len(header)} columns, found {len(line.split(chr(9)))}")
    df = pd.read_csv(io.BytesIO(raw), sep="\t", dtype=str, keep_default_na=False)
    if df.empty:
        raise SessionFileError("no trials")
    return df, notes


def _checked(path: Path, df: pd.DataFrame, notes: list[str]) -> pd.DataFrame:
    """A table of this layout typed and checked against the records' contract (core/trial_schema.py)."""
    older = [c for c in COLUMNS if c.added and c.name not in df.columns]
    for c in older:  # a table written before these columns existed
        df[c.name] = "n/a"
    if older:
        notes.append(f"{path.name}: written before column {', '.join(c.name for c in older)} "
                     f"(version {older[0].added}); read as n/a")
    try:
        check_table(df)
    except SchemaError as err:
        raise SessionFileError(str(err)) from None
    out = _typed(df, list(df.columns))
    _check_rows(out)
    out.insert(0, "subject", path.parts[-4].removeprefix("sub-"))
    out.insert(1, "session", path.parts[-3].removeprefix("ses-"))
    if (out["rt"] < 0).any():
        k = out.index[out["rt"] < 0][0]
        raise SessionFileError(f"line {k + 2}: column rt must be seconds >= 0 or n/a, got {df['rt'][k]!r}")
    return out


def _legacy(path: Path, df: pd.DataFrame, meta: dict | None, notes: list[str]) -> pd.DataFrame:
    """A table of the earlier layout (no beh/ folder), its RTs in the protocol's time."""
    out = _check_legacy(df)
    notes.append(f"{path.name}: earlier record layout (no beh/ folder); read as such")
    speed = float((meta or {}).get("Speed") or 1.0)
    if speed != 1.0:
        out["rt"] = out["rt"] * speed
        notes.append(f"{path.name}: run at --speed {speed:g}: RTs multiplied by {speed:g}")
    return out


ORIGINS = {"lab": "run_session", "online": "import_online", "simulate": "simulate",
           "unknown": "the sidecar does not say"}


def origin(meta: dict | None) -> str:
    """Where a session was recorded: 'online' (a browser, through import_online), 'lab'
    (run_session: its sidecar lists runs), 'simulate' (simulated, no runs), or 'unknown'."""
    meta = meta or {}
    if meta.get("Online"):
        return "online"
    if meta.get("Runs"):
        return "lab"
    return "simulate" if meta.get("Simulated", meta.get("simulated")) else "unknown"


BIDS_PATH = re.compile(r"sub-(?P<sub>[A-Za-z0-9]+)/ses-(?P<ses>[A-Za-z0-9]+)/(?:beh/)?"
                       r"sub-(?P=sub)_ses-(?P=ses)_task-gaitsearch_beh\.tsv")


def _study(path: Path) -> tuple[str, str] | None:
    """(protocol settings hash, stimulus manifest hash) from a session's sidecar, None if unknown."""
    try:
        meta = json.loads(path.with_suffix(".json").read_text())
        return meta["ProtocolSettingsSHA256"], meta["StimulusManifestSHA256"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def load_results(folder: str | Path) -> Loaded:
    """Every session of the dataset `folder`, validated: sub-<label>/ses-<label>/beh/ (or the earlier
    layout without beh/) directly under `folder`, each file named for its folders.

    Session files anywhere else (a backup copy of a subject's folder, another dataset below this
    one) and files with the same trials as another (a copy under another label) are reported and
    not read: pooling them would count one participant twice. Sessions of different protocol
    settings or stimulus sets cannot be pooled either: SessionFileError names the files of each.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such folder")
    loaded = Loaded(pd.DataFrame())
    bodies = _session_files(folder, loaded)
    _tables_missing(folder, loaded)
    candidates = []
    for paths in bodies.values():
        if len(paths) > 1:
            names = ", ".join(str(p.relative_to(folder)) for p in paths)
            for p in paths:
                loaded.skipped.append((str(p), f"the same trials are in {names}: one is a copy; none of them is "
                                       "read until the copies are removed"))
        else:
            candidates.append(paths[0])
    _one_study(folder, candidates)
    frames = []
    for path in sorted(candidates):
        try:
            df, note = read_session(path)
        except (SessionFileError, UnicodeDecodeError, pd.errors.ParserError) as err:
            loaded.skipped.append((str(path), str(err)))
            continue
        frames.append(df)
        loaded.files.append(str(path))
        if note:
            loaded.notes.append(note)
    if frames:
        loaded.trials = pd.concat(frames, ignore_index=True)
    return loaded


def _session_files(folder: Path, loaded: Loaded) -> dict[str, list[Path]]:
    """The session tables at their place in the dataset, by the digest of their trials; the others
    said in `loaded`."""
    bodies: dict[str, list[Path]] = {}
    for path in sorted(folder.rglob(PATTERN)):
        rel = path.relative_to(folder)
        if rel.parts[0] == "derivatives":
            continue
        if any(part.startswith(".") for part in rel.parts):
            loaded.notes.append(f"{rel.parent}: left by a writer that was interrupted (a session is written whole "
                                "into a hidden folder first); not read, and removed when that session is written again")
            continue
        if not BIDS_PATH.fullmatch(rel.as_posix()):
            loaded.skipped.append((str(path), "not at sub-<label>/ses-<label>/beh/ of this dataset under its own "
                                   "labels (a copy, or another dataset inside this one?): not read"))
            continue
        try:
            body = path.read_bytes().partition(b"\n")[2]
        except OSError as err:
            loaded.skipped.append((str(path), f"cannot be read ({err.strerror})"))
            continue
        bodies.setdefault(hashlib.sha256(body).hexdigest(), []).append(path)
    return bodies


def _tables_missing(folder: Path, loaded: Loaded) -> None:
    """Each session sidecar whose trial table is gone, said in `loaded`."""
    for sidecar in sorted(folder.glob("sub-*/ses-*/beh/*_task-gaitsearch_beh.json")):
        if not sidecar.with_suffix(".tsv").exists():
            try:
                meta = json.loads(sidecar.read_text())
                said = f" (it says {meta.get('Status')}, {meta.get('TrialsFinished')} trials)" if isinstance(meta,
                    dict) else ""
            except (OSError, ValueError):
                said = ""
            loaded.skipped.append((str(sidecar), f"a session sidecar without its trial table{said}: the table was "
                                   "deleted or never written; that session is not in the analysis"))


def _one_study(folder: Path, candidates: list[Path]) -> None:
    """SessionFileError naming the files of each where sessions of different protocol settings or
    stimulus sets would be pooled."""
    studies: dict[tuple[str, str] | None, list[Path]] = {}
    for path in sorted(candidates):
        studies.setdefault(_study(path), []).append(path)
    known = [k for k in studies if k is not None]
    if len(known) > 1:
        groups = "; ".join(f"protocol settings {k[0][:12]}, stimulus set {k[1][:12]}: "
                           + ", ".join(str(p.relative_to(folder)) for p in studies[k]) for k in known)
        raise SessionFileError(f"{folder} holds sessions of {len(known)} different protocols or stimulus sets, which "
                               f"cannot be pooled ({groups}); put each study's sessions in a dataset of its own")
