"""The result files of an online session as import_online reads them (experiment/online/ingest.py): the page's
downloads, JATOS result files and archives, each bounded in size, parsed into the session's records with the hash chain
checked, and where JATOS filed each one."""
from __future__ import annotations

import hashlib
import json
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from core.commands import CommandError

# what is read from one file, and from all members of one archive (uncompressed): a result file of a
# whole session is well under a megabyte, so these only stop a mistaken or hostile file
MAX_FILE_BYTES = 64 * 2 ** 20


MAX_ARCHIVE_BYTES = 256 * 2 ** 20


class OnlineImportError(CommandError, ValueError):
    """A result file cannot be imported; the message names the file and line."""


@dataclass
class OnlineSession:
    """One subject's session as the page recorded it."""

    source: str
    start: dict
    resumes: list[dict] = field(default_factory=list)  # a reload on a static host continues the chain
    rows: list[dict] = field(default_factory=list)
    row_sources: list[str] = field(default_factory=list)  # file:line of each row
    resumed_at: list[int] = field(default_factory=list)  # how many rows came before each resume
    displays: list[tuple[int, dict]] = field(default_factory=list)  # (run, "display" record): the display changed
    # (run, "fullscreen" record): began, ended, refused
    fullscreen: list[tuple[int, dict]] = field(default_factory=list)
    frame_intervals: list[list[float]] = field(default_factory=list)
    end: dict | None = None
    cut: str | None = None  # where the file was cut off mid-line: the line dropped, those before it kept
    received: dict | None = None  # how the records reached the lab (:func:`how_received`)
    # a part that continues another result's chain (under JATOS, a participant who came back in a new
    # study result): the hash of the line it follows; `start` is then its first record, a "resume"
    continues: str | None = None
    tail: str = ""  # the hash of its last line
    # after each line (by its hash): how many rows, resumes, display and full-screen records came
    marks: dict[str, tuple[int, int, int, int]] = field(default_factory=dict)
    superseded: list[dict] = field(default_factory=list)  # rows a continuation ran again (:meth:`join`)

    def counts(self) -> tuple[int, int, int, int]:
        return len(self.rows), len(self.resumes), len(self.displays), len(self.fullscreen)

    def join(self, part: "OnlineSession") -> None:
        """Append a part that continues this session's chain after one of its lines (part.continues):
        its last, or an earlier one where the participant left before the batch session heard of the
        last records (the page's progress is written after JATOS takes each record). The records after
        that line were run again by the part: their rows are kept in `superseded`, not in the table. A
        display or full-screen record after it happened all the same (the tab hidden as the
        participant left): it stays with its run, or, where that run is superseded too (a reload
        after that line), goes to `superseded` with the run's resume."""
        rows, resumes, displays, full = self.marks[part.continues]
        self.superseded += [{"Trial": r.get("trial") if isinstance(r, dict) else None, "Row": r, "From": self.source}
                            for r in self.rows[rows:]]
        self.superseded += [{"Trial": None, "Record": r, "From": self.source}
                            for r in self.resumes[resumes:] + [d for run, d in self.displays[displays:] +
                                                               self.fullscreen[full:] if run > resumes]]
        del self.rows[rows:], self.row_sources[rows:], self.frame_intervals[rows:], self.resumes[resumes:], \
            self.resumed_at[resumes:]
        self.displays = [(run, d) for run, d in self.displays if run <= resumes]
        self.fullscreen = [(run, f) for run, f in self.fullscreen if run <= resumes]
        offset = self.counts()
        self.marks.update({h: (r + offset[0], k + offset[1] + 1, d + offset[2], f + offset[3])
                           for h, (r, k, d, f) in part.marks.items()})
        runs = 1 + len(self.resumes)
        self.resumes += [part.start] + part.resumes
        self.resumed_at += [len(self.rows)] + [len(self.rows) + k for k in part.resumed_at]
        self.displays += [(runs + run, d) for run, d in part.displays]
        self.fullscreen += [(runs + run, f) for run, f in part.fullscreen]
        self.rows += part.rows
        self.row_sources += part.row_sources
        self.frame_intervals += part.frame_intervals
        self.end, self.cut, self.tail = part.end, part.cut, part.tail
        if self.received is not None:
            self.received = dict(self.received, Continued=self.received.get("Continued", []) + [part.received])

    @property
    def key(self) -> str:
        return f"{self.start['subject']}/{self.start['session']}"


def _bounded(stream, name: str, limit: int) -> bytes:
    """All of a stream, or OnlineImportError once it passes `limit` bytes (read in blocks, so a
    compressed bomb is never inflated past the limit)."""
    chunks, size = [], 0
    while block := stream.read(1 << 20):
        size += len(block)
        if size > limit:
            raise OnlineImportError(f"{name}: larger than {limit >> 20} MB uncompressed; a session's results are far "
                                    "smaller: not read")
        chunks.append(block)
    return b"".join(chunks)


def result_texts(path: Path) -> list[tuple[str, str, str | None]]:
    """(name, text, archive member or None) of each result text in a file: the file itself, or each
    data file of an archive (each at most MAX_FILE_BYTES, an archive's together at most MAX_ARCHIVE_BYTES)."""
    with open(path, "rb") as f:
        if not zipfile.is_zipfile(f):
            f.seek(0)
            return [(str(path), _bounded(f, str(path), MAX_FILE_BYTES).decode("utf-8"), None)]
    out, total = [], 0
    with zipfile.ZipFile(path) as z:
        for info in sorted(z.infolist(), key=lambda i: i.filename):
            n = info.filename
            if n.endswith("/") or not (n.endswith(".txt") or n.endswith(".jsonl")):
                continue
            with z.open(info) as member:
                data = _bounded(member, f"{path}:{n}", min(MAX_FILE_BYTES, MAX_ARCHIVE_BYTES - total))
            total += len(data)
            out.append((f"{path}:{n}", data.decode("utf-8"), n))
    return out


def parse(name: str, text: str) -> list[OnlineSession]:
    """The sessions in one result text (a chain may start again: JATOS appends study runs); none
    in a blank text."""
    sessions: list[OnlineSession] = []
    prev = ""
    # only "\n" ends a line: str.splitlines() also splits at U+2028 and other characters a string may hold
    lines = [line.removesuffix("\r") for line in text.split("\n")]
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        where = f"{name}:{number}"
        try:
            outer = json.loads(line)
            body, link, digest = outer["body"], outer["prev"], outer["hash"]
            if not all(isinstance(x, str) for x in (body, link, digest)):
                raise TypeError("body, prev and hash must be text")
            payload = json.loads(body)
        except (ValueError, KeyError, TypeError, RecursionError):  # RecursionError: JSON nested thousands deep
            if number == len(lines) and not text.endswith("\n") and sessions:
                # the file ends inside its last line (a download or copy cut short): that line is lost,
                # every whole line before it is kept, and the session is incomplete
                sessions[-1].cut = where
                break
            raise OnlineImportError(f"{where}: not a result line of this experiment (expected JSON with "
                                    f"body, prev, hash)") from None
        if hashlib.sha256((link + body).encode()).hexdigest() != digest:
            raise OnlineImportError(f"{where}: the line was changed after the page wrote it (its hash does not match)")
        _add_record(sessions, where, payload, link, prev=prev)
        prev = sessions[-1].tail = digest
        sessions[-1].marks[digest] = sessions[-1].counts()
    if not sessions and text.strip():  # a blank text holds none (JATOS's data.txt of a participant who left)
        raise OnlineImportError(f"{name}: no session in this file")
    return sessions


def _add_record(sessions: list[OnlineSession], where: str, payload, link: str, *, prev: str) -> None:
    """One record of the chain put where it belongs: a new session, or the last one's trial, resume,
    display change or end."""
    kind = payload.get("type") if isinstance(payload, dict) else None
    if kind == "start":
        if link != "":
            raise OnlineImportError(f"{where}: a session start that continues another chain")
        sessions.append(OnlineSession(where, payload))
    elif kind == "resume" and link != prev and link != "":
        # the first record of a study result that continues another's chain (joined on import)
        sessions.append(OnlineSession(where, payload, continues=link))
    elif link != prev or not sessions:
        raise OnlineImportError(f"{where}: a line is missing or out of order before this one (the chain is broken)")
    elif sessions[-1].end is not None:  # the page writes nothing after a session's end but a new start
        raise OnlineImportError(f"{where}: a {kind!r} record after the session's end record")
    elif kind == "trial":
        sessions[-1].rows.append(payload.get("row"))
        sessions[-1].row_sources.append(where)
        sessions[-1].frame_intervals.append(payload.get("frame_intervals_ms") or [])
    elif kind == "resume":
        first = sessions[-1].start  # a continuation's resumes are checked against its own first, then on joining
        if any(payload.get(k) != first.get(k) for k in ("export_id", "subject", "session")):
            raise OnlineImportError(f"{where}: a resumed session that is not the one it continues")
        sessions[-1].resumes.append(payload)
        sessions[-1].resumed_at.append(len(sessions[-1].rows))
    elif kind == "display":
        sessions[-1].displays.append((len(sessions[-1].resumes), payload))
    elif kind == "fullscreen":
        sessions[-1].fullscreen.append((len(sessions[-1].resumes), payload))
    elif kind == "end":
        sessions[-1].end = payload
    else:
        raise OnlineImportError(f"{where}: unknown record type {kind!r}")


JATOS_FOLDER = re.compile(r"(?:^|/)study_result_(\d+)/")


def jatos_workers(path: Path) -> dict[int, int | None]:
    """study result id -> worker id from a JATOS results archive's metadata.json (none where the
    archive has no such file or it is not JATOS's)."""
    try:
        with zipfile.ZipFile(path) as z, z.open("metadata.json") as member:
            meta = json.loads(_bounded(member, f"{path}:metadata.json", MAX_FILE_BYTES))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, OnlineImportError):
        return {}
    studies = meta.get("data") if isinstance(meta, dict) else None
    found = {}
    for study in studies if isinstance(studies, list) else []:
        for result in (study.get("studyResults") or []) if isinstance(study, dict) else []:
            if isinstance(result, dict) and isinstance(result.get("id"), int):
                found[result["id"]] = result.get("workerId")
    return found


def how_received(session: OnlineSession, member: str | None, workers: dict[int, int | None]) -> dict:
    """How the session's records reached the lab (the sidecar's Online.Received), refusing a session
    found under a JATOS study result it was not recorded for: JATOS files each result's data under
    study_result_<id>/ (and its worker in metadata.json), and the page records the ids JATOS gave it,
    so a session in another result's folder is not what JATOS received for that result."""
    folder = JATOS_FOLDER.search(member) if member is not None else None
    if folder is None:
        return {"From": "file", "Checked": "the chain and the export only: as trustworthy as the file's sender"}
    result = int(folder.group(1))
    ids = session.start.get("jatos_ids") if isinstance(session.start.get("jatos_ids"), dict) else {}
    where = session.source
    if ids.get("study_result_id") != result:
        raise OnlineImportError(f"{where}: in JATOS's folder of study result {result}, but recorded "
                                + (f"for study result {ids.get('study_result_id')}" if ids else "outside JATOS")
                                + ": not the data JATOS received for that result (a file put there by hand?)")
    if result in workers and workers[result] != ids.get("worker_id"):
        raise OnlineImportError(f"{where}: JATOS's metadata.json gives study result {result} to worker "
                                f"{workers[result]}, the records say worker {ids.get('worker_id')}")
    return {"From": "JATOS", "StudyResultId": result, "WorkerId": ids.get("worker_id"),
            "Checked": "the study result's folder" + (" and metadata.json's worker" if result in workers else "")}


def same_records(a: OnlineSession, b: OnlineSession) -> bool:
    """Whether two parsed sessions hold the same records (wherever they were read from)."""
    return (a.start, a.resumes, a.rows, a.frame_intervals, a.end, a.cut is None) == \
        (b.start, b.resumes, b.rows, b.frame_intervals, b.end, b.cut is None)
