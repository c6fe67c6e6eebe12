"""Injected file-system faults for the fault-injection tests (tests/test_faults.py).

The tests run as root in CI, where permission bits do not stop a write, and mounting a small
tmpfs needs privileges a CI container may lack; so the faults are injected at the system-call
wrappers Python code reaches (open, os.open, os.write, os.mkdir, os.replace), for paths under one
folder only, with the errno a real read-only or full file system gives.
"""
from __future__ import annotations

import builtins
import errno
import io
import os
from pathlib import Path


def _under(path, folder: Path) -> bool:
    try:
        return Path(os.path.abspath(os.fsdecode(path))).is_relative_to(folder)
    except (TypeError, ValueError):
        return False


def _fd_under(fd: int, folder: Path) -> bool:
    try:
        return _under(os.readlink(f"/proc/self/fd/{fd}"), folder)
    except OSError:
        return False


def read_only(monkeypatch, folder: Path) -> None:
    """Every write under `folder` fails with EROFS, as on a read-only mount; reads still work."""
    folder = Path(folder).resolve()

    def refuse(path):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), os.fsdecode(path))

    real_open, real_os_open, real_mkdir, real_replace = builtins.open, os.open, os.mkdir, os.replace

    def fake_open(file, mode="r", *a, **k):
        if isinstance(file, (str, bytes, os.PathLike)) and any(c in mode for c in "wax+") and _under(file, folder):
            refuse(file)
        return real_open(file, mode, *a, **k)

    def fake_os_open(path, flags, *a, **k):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and _under(path, folder):
            refuse(path)
        return real_os_open(path, flags, *a, **k)

    def fake_mkdir(path, *a, **k):
        if _under(path, folder) and not os.path.isdir(path):
            refuse(path)
        return real_mkdir(path, *a, **k)

    def fake_replace(src, dst, *a, **k):
        if _under(dst, folder) or _under(src, folder):
            refuse(dst)
        return real_replace(src, dst, *a, **k)

    monkeypatch.setattr(builtins, "open", fake_open)
    monkeypatch.setattr(io, "open", fake_open)
    monkeypatch.setattr(os, "open", fake_os_open)
    monkeypatch.setattr(os, "mkdir", fake_mkdir)
    monkeypatch.setattr(os, "replace", fake_replace)
    monkeypatch.setattr(os, "rename", fake_replace)


class FullDisk:
    """os.write to files under `folder` fails with ENOSPC after `budget` more bytes (the bytes that
    fit are written, as a real full disk does); `free()` gives the space back."""

    def __init__(self, monkeypatch, folder: Path, budget: int):
        self.folder, self.budget = Path(folder).resolve(), budget
        real_write = os.write

        def write(fd, data):
            if self.budget is None or not _fd_under(fd, self.folder):
                return real_write(fd, data)
            if self.budget <= 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            n = real_write(fd, bytes(data[: self.budget]))
            self.budget -= n
            return n
        monkeypatch.setattr(os, "write", write)

    def free(self) -> None:
        self.budget = None
