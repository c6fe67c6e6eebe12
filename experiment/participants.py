"""participants.tsv and participants.json of a results folder: one row a participant, the columns other tools added
kept, simulated participants marked, and removed only with their own files."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from core.atomic import write_json, write_text
from core.trial_schema import PARTICIPANT_COLUMNS, TASK, session_paths

from .locks import _participants_lock
from .record_errors import RecordError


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
            raise RecordError(f"{path}, line {n}: {len(cells)} cells under a header of {len(header)}: a cell with a "
                              "tab or a row cut short or run on; mend that line (nothing was changed)")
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
    write_text(Path(results) / "participants.tsv",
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
        raise RecordError(f"{path}: a JSON {type(have).__name__}, not an object of column descriptions; mend it or "
                          "move it aside (nothing was changed)")
    missing = {k: v for k, v in PARTICIPANT_COLUMNS.items() if k not in have}
    if missing or not path.exists():
        write_json(path, {**have, **missing})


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
