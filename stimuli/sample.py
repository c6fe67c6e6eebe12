"""The sample walks a set is built from, and where they came from. A folder's takes are named by
their files' digests at once and parsed only when a build needs them: a set found up to date, or
kept in the cache, is never parsed."""
from __future__ import annotations

import hashlib
import sys
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import synthesis

from .protocol import Protocol
from .store import sha256_file

if TYPE_CHECKING:
    from synthesis.motion import Motion


@dataclass(frozen=True, eq=False)
class SampleWalks:
    """The sample walks and where they came from.

    reader : list of Motion, or a callable returning them
        The walks, or what reads them when they are first asked for (:attr:`motions`).
    inputs : list of dict
        [{name, sha256, source}], one per take, in the walks' order.
    label : str
        What the sample is called in a set's name and manifest (the folder's or data set's name).
    """

    reader: "list[Motion] | Callable[[], list[Motion]]"
    inputs: list[dict]
    label: str

    @cached_property
    def motions(self) -> "list[Motion]":
        return self.reader() if callable(self.reader) else list(self.reader)


def walks_from_folder(folder: str | Path) -> SampleWalks:
    """The BVH takes of a folder (read when first used; a missing folder or one without takes is
    refused now, naming it)."""
    folder = Path(folder)
    files = synthesis.bvh_files(folder)
    inputs = [{"name": p.stem, "sha256": sha256_file(p), "source": str(p)} for p in files]
    return SampleWalks(lambda: synthesis.read_bvh_folder(folder), inputs, folder.name)


def walks_from_dataset(name: str, protocol: Protocol) -> SampleWalks:
    """A named sample: 'demo' (built in, synthetic) or a data set the downloader fetches."""
    if name == "demo":
        from synthesis.bvh import bvh_text
        n, seed = protocol.stimuli.demo_walkers, protocol.stimuli.seed
        motions = synthesis.demo_walkers(n=n, seed=seed)
        inputs = [{"name": m.name, "sha256": hashlib.sha256(bvh_text(m).encode()).hexdigest(),
                   "source": f"synthesis.demo_walkers(n={n}, seed={seed}) (synthetic)"} for m in motions]
        return SampleWalks(motions, inputs, "demo")
    folder = synthesis.datasets.fetch(name)
    ds = synthesis.datasets.DATASETS[name]
    print(f"sample walks: the {name} data set ({ds.licence}; {ds.citation}), in {folder}", file=sys.stderr)
    walks = walks_from_folder(folder)
    return SampleWalks(walks.reader, walks.inputs, name)
