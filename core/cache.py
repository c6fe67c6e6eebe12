"""What was computed once, kept by what it was computed from: takes on the figure, fitted spaces and
built sets, in the user cache folder (the downloader's), so that building the same inputs again
reads them instead.

An entry is named by a key, the SHA-256 of everything it depends on: the input's content, the
settings and the code that computes it (:func:`code_digest`), so that a change to any of them is a
new key and nothing stale is ever read. An entry is one file, ``<root>/<kind>/<key>.pickle``: a
header line with the SHA-256 of the body, then the body (a pickle). It is written under a temporary
name and renamed into place; a reader checks the body's digest, so a damaged or half-written entry
(a full disk, a kill during the write, an edit) is found, deleted and computed again, never used.
No entry is fsynced: one lost in a crash is computed again. Each kind keeps its newest entries
(by last use, as many as it is made with). joblib.Memory does the like, but it keys a call by pickling
its arguments (a whole sample of takes each time) and knows only the decorated function's code.

Environment: ``GAIT_EXAGGERATION_CACHE`` is the folder in place of the user cache folder.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .provenance import ROOT

MAGIC = b"gait-exaggeration cache 1 "


def cache_root() -> Path:
    """The user cache folder (platformdirs), or ``GAIT_EXAGGERATION_CACHE``."""
    env = os.environ.get("GAIT_EXAGGERATION_CACHE")
    if env:
        return Path(env)
    import platformdirs
    return Path(platformdirs.user_cache_dir("gait-exaggeration"))


@functools.lru_cache(maxsize=None)
def code_digest(*packages: str) -> str:
    """SHA-256 over the Python source of `packages` (top-level package folders), at every depth."""
    h = hashlib.sha256()
    for pkg in packages:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            h.update(f.relative_to(ROOT).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def key_of(*parts: Any) -> str:
    """SHA-256 over parts: bytes as they are, anything else as sorted JSON."""
    h = hashlib.sha256()
    for part in parts:
        data = part if isinstance(part, bytes) else json.dumps(part, sort_keys=True, default=repr).encode()
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


class Cache:
    """Entries of one kind ('takes', 'spaces', 'sets'); a cache that is not `enabled` keeps nothing.

    keep : int, default=12
        How many entries of the kind are kept (the newest by last use): a space of the 175 shared
        takes is 47 MB, a paper set 15 MB, a take on the figure 0.3 MB.
    root : Path or None, default=None
        The folder; None is :func:`cache_root`.
    """

    def __init__(self, kind: str, *, enabled: bool = True, keep: int = 12, root: Path | None = None):
        self.kind = kind
        self.enabled = enabled
        self.keep = keep
        self.folder = (root or cache_root()) / kind

    def get(self, key: str, default: Any = None) -> Any:
        """The entry's value, or `default` where there is none or it is damaged (then deleted)."""
        if not self.enabled:
            return default
        path = self.folder / f"{key}.pickle"
        try:
            with open(path, "rb") as f:
                head, body = f.readline(), f.read()
        except OSError:
            return default
        if head != MAGIC + hashlib.sha256(body).hexdigest().encode() + b"\n":
            path.unlink(missing_ok=True)
            return default
        try:
            value = pickle.loads(body)
        except Exception:  # a pickle of classes since renamed: as good as damaged
            path.unlink(missing_ok=True)
            return default
        with contextlib.suppress(OSError):  # a cache is a help, never a cause of failure
            os.utime(path)  # its last use, for pruning
        return value

    def put(self, key: str, value: Any) -> None:
        """Keep `value` under `key`. A cache that cannot be written (a full disk, no rights) is
        skipped: the result is only computed again next time."""
        if not self.enabled:
            return
        body = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        path = self.folder / f"{key}.pickle"
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        with contextlib.suppress(OSError):  # a cache is a help, never a cause of failure
            self.folder.mkdir(parents=True, exist_ok=True)
            try:
                with open(tmp, "wb") as f:
                    f.write(MAGIC + hashlib.sha256(body).hexdigest().encode() + b"\n")
                    f.write(body)
                os.replace(tmp, path)
            finally:
                tmp.unlink(missing_ok=True)
            self._prune()

    def get_or_make(self, key: str, make: Callable[[], Any]) -> Any:
        """The entry, or make() kept under `key`."""
        missing = object()
        value = self.get(key, missing)
        if value is missing:
            value = make()
            self.put(key, value)
        return value

    def _prune(self) -> None:
        entries = sorted(self.folder.glob("*.pickle"), key=lambda p: p.stat().st_mtime, reverse=True)
        for old in entries[self.keep:]:
            old.unlink(missing_ok=True)


