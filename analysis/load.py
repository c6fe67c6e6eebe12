"""Reading session files: find every session TSV under a folder, validate it, collect the trials.

A file that cannot be read as a session (missing columns, wrong values, a row cut short) is
reported by name and left out; the other files are read. A session that ended early (aborted) but
whose rows are whole is read, and reported as incomplete. A session run with `--speed N` (tests,
demos: every presentation and the autopilot's responses N times faster) has its RTs multiplied by
N back to real time, and is reported as such.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

REQUIRED = ["subject", "session", "trial", "block", "practice", "target", "m", "distractors", "positions",
            "target_position", "rt", "correct", "n_clicks", "clicks", "onset_time", "dropped_frames"]
PATTERN = "*_task-gaitsearch_beh.tsv"


@dataclass
class Loaded:
    trials: pd.DataFrame
    files: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (file, why)
    notes: list[str] = field(default_factory=list)


class SessionFileError(ValueError):
    pass


def _check(df: pd.DataFrame, path: Path) -> pd.DataFrame:
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise SessionFileError(f"missing columns {', '.join(missing)}")
    if df.empty:
        raise SessionFileError("no trials")
    out = df.copy()
    for col, kind in (("trial", int), ("block", int), ("target_position", int), ("n_clicks", int),
                      ("dropped_frames", int)):
        vals = pd.to_numeric(out[col], errors="coerce")
        if vals.isna().any() or (vals % 1 != 0).any():
            bad = out.index[vals.isna() | (vals % 1 != 0)][0]
            raise SessionFileError(f"line {bad + 2}: column {col} must be a whole number, got {df[col][bad]!r}")
        out[col] = vals.astype(int)
    for col in ("m", "onset_time"):
        vals = pd.to_numeric(out[col], errors="coerce")
        if vals.isna().any():
            bad = out.index[vals.isna()][0]
            raise SessionFileError(f"line {bad + 2}: column {col} must be a number, got {df[col][bad]!r}")
        out[col] = vals.astype(float)
    rt = pd.to_numeric(out["rt"].replace("n/a", np.nan), errors="coerce")
    bad_rt = rt.isna() & (out["rt"] != "n/a")
    if bad_rt.any() or (rt < 0).any():
        bad = out.index[bad_rt | (rt < 0)][0]
        raise SessionFileError(f"line {bad + 2}: column rt must be seconds >= 0 or n/a, got {df['rt'][bad]!r}")
    out["rt"] = rt
    for col in ("practice", "correct"):
        if not out[col].isin(["0", "1"]).all():
            bad = out.index[~out[col].isin(["0", "1"])][0]
            raise SessionFileError(f"line {bad + 2}: column {col} must be 0 or 1, got {df[col][bad]!r}")
        out[col] = out[col] == "1"
    out["simulated"] = (out["simulated"] == "1") if "simulated" in out.columns else False
    if "timed_out" in out.columns:
        out["timed_out"] = out["timed_out"] == "1"
    if out["trial"].duplicated().any():
        raise SessionFileError(f"trial {int(out['trial'][out['trial'].duplicated()].iloc[0])} appears twice")
    out["file"] = str(path)
    return out


def read_session(path: Path) -> tuple[pd.DataFrame, str | None]:
    """One session's trials, and a note when the session is incomplete. Raises SessionFileError."""
    raw = path.read_bytes()
    if not raw.strip():
        raise SessionFileError("empty file")
    if not raw.endswith(b"\n"):
        raise SessionFileError("the last row is cut short (the session was interrupted while writing)")
    lines = raw.decode("utf-8", errors="replace").split("\n")[:-1]
    header = lines[0].split("\t")
    for k, line in enumerate(lines[1:], start=2):
        if len(line.split("\t")) != len(header):
            raise SessionFileError(f"line {k}: expected {len(header)} columns, found {len(line.split(chr(9)))}")
    df = pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False)
    df = _check(df, path)
    note = None
    sidecar = path.with_suffix(".json")
    if sidecar.exists():
        try:
            meta = json.loads(sidecar.read_text())
            planned = len(meta.get("Design", {}).get("Trials", []))
            if planned and len(df) < planned:
                note = f"{path.name}: incomplete session ({len(df)} of {planned} trials, status {meta.get('Status')})"
            if meta.get("simulated"):
                df["simulated"] = True
            speed = float(meta.get("Speed") or 1.0)
            if speed != 1.0:
                df["rt"] = df["rt"] * speed
                note = (note + "; " if note else f"{path.name}: ") + f"run at --speed {speed:g}: RTs multiplied by {speed:g}"
        except (json.JSONDecodeError, OSError):
            note = f"{path.name}: its JSON sidecar could not be read"
    return df, note


def load_results(folder: str | Path) -> Loaded:
    """Every session TSV under `folder` (BIDS layout sub-*/ses-*/...), validated."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such folder")
    frames, loaded = [], Loaded(pd.DataFrame())
    for path in sorted(folder.rglob(PATTERN)):
        if "derivatives" in path.parts:
            continue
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
