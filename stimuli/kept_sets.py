"""What names a set's inputs (its key), and built sets kept in the user cache by it
(:mod:`core.cache`): building the same protocol on the same takes with the same code again
writes the kept files instead of computing them. Nothing here loads the synthesis, so a set
found up to date or kept costs no more than reading it."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

from core.cache import Cache, code_digest, key_of
from core.provenance import VERSION

from .protocol import Protocol
from .sample import SampleWalks
from .store import FORMAT


def code_fingerprint() -> str:
    """SHA-256 over the source of the packages a set is computed by, so that a code change
    (not only a version bump) makes an existing set out of date."""
    return code_digest("core", "synthesis", "stimuli")


def input_key(protocol: Protocol, walks: SampleWalks, targets, fix_feet: bool, *, fix_arms: bool) -> str:
    """The key a set's manifest records: its format, the code, the protocol's [stimuli], the takes'
    names and digests, the targets and the clean-up."""
    # a set is made from the protocol's [stimuli] alone: the run's sections (timing, display, its text
    # and language, the online platform) never make it stale
    stimuli = hashlib.sha256(json.dumps(protocol.stimuli.model_dump(), sort_keys=True).encode()).hexdigest()
    blob = {"format": FORMAT, "version": VERSION, "code": code_fingerprint(),
            "stimuli": stimuli, "inputs": [(i["name"], i["sha256"]) for i in walks.inputs],
            "targets": targets, "fix_feet": fix_feet, "fix_arms": fix_arms}
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


class KeptSets:
    """Built sets by what their every byte depends on: the set's key, and what its manifest copies
    besides (the protocol file as it is, where the takes were read from, the sample's name)."""

    def __init__(self, *, enabled: bool):
        self._cache = Cache("sets", enabled=enabled)

    @staticmethod
    def name(key: str, protocol: Protocol, walks: SampleWalks) -> str:
        return key_of("set", key, protocol.path, protocol.sha256, walks.inputs, walks.label)

    def get(self, name: str) -> dict[str, bytes] | None:
        """{file relative to the set: its bytes}, or None."""
        return self._cache.get(name)

    def put(self, name: str, folder: Path) -> None:
        self._cache.put(name, {p.relative_to(folder).as_posix(): p.read_bytes()
                               for p in sorted(folder.rglob("*")) if p.is_file()})

    @staticmethod
    def write(files: dict[str, bytes], folder: Path) -> None:
        for rel, data in files.items():
            path = folder / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
