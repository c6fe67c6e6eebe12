"""One way to write a file or a folder whole or not at all: a reader, or a rerun after a kill or a
full disk, finds the old one whole or the new one whole, never half of one.

A file is written under a temporary name of the writing process (`.<name>.tmp-<pid>`: two writers
never share one), flushed, fsynced and renamed into place, and the folder is fsynced. A folder is
made under `.<name>.partial-<pid>`, every file in it fsynced, then exchanged with the old one in one
system call where the system can (renameat2, RENAME_EXCHANGE). What a killed writer left is cleared
by the next one (:func:`clear_leftovers`)."""
from __future__ import annotations

import contextlib
import glob
import json
import os
import shutil
from pathlib import Path


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_text(path: Path, text: str, *, newline: str | None = None) -> None:
    """Write `text` to `path` whole or not at all (see the module notes); `newline` as for open()."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "w", newline=newline) as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    fsync_dir(path.parent)


def write_json(path: Path, data: dict, *, indent: int = 1) -> None:
    """Write `data` as JSON whole or not at all."""
    write_text(Path(path), json.dumps(data, indent=indent))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        pass
    return True


def clear_leftovers(out: Path) -> list[Path]:
    """What a killed writer of `out` left beside it, removed: its `.<name>.partial-<pid>` and
    `.<name>.old-<pid>` (a folder or file) whose process is gone; an old `out` swapped out just before
    the kill is put back first where `out` is missing, so nothing whole is lost. A living process's
    are left alone. Returns what was removed."""
    out = Path(out)
    removed = []
    for kind in ("old", "partial"):
        for p in sorted(out.parent.glob(f".{glob.escape(out.name)}.*{kind}-*")):
            pid = p.name.rsplit("-", 1)[-1]
            if not pid.isdigit() or _alive(int(pid)):
                continue
            if kind == "old" and not out.exists():
                os.replace(p, out)
                continue
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
            removed.append(p)
    return removed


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


def replace_folder(new: Path, old: Path) -> None:
    """Put the folder `new` in the place of `old` (which may not exist) so that a reader sees the old
    folder whole or the new one whole: the two are exchanged in one system call and the old is
    removed; where the system cannot exchange, renamed one after the other (the place is then empty
    for an instant, never half written)."""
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


@contextlib.contextmanager
def new_folder(out: Path):
    """Yields a fresh temporary folder beside `out`; when the block ends without an error its files
    are fsynced and it takes the place of `out` (:func:`replace_folder`), else it is removed. A
    killed earlier writer's leftovers are cleared first."""
    out = Path(out)
    clear_leftovers(out)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        yield tmp
        for p in tmp.rglob("*"):
            if p.is_file():
                with open(p, "rb") as f:
                    os.fsync(f.fileno())
        replace_folder(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
