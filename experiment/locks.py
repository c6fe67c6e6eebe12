"""Locks of a results folder (fcntl, in its hidden .locks/ folder): one writer of a session, and of participants.tsv,
at a time; the holder named when another waits or is refused."""
from __future__ import annotations

import contextlib
import fcntl
import os
import time
from pathlib import Path

from core.provenance import stamp

from .record_errors import RecordError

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
