"""Which walkers a set makes its targets: the protocol's names, or `targets = N` drawn at random
(the protocol's seed) among the walkers whose levels stay distinct.

A walker whose exaggeration the synthesis limits hold back hard reaches the same m at two adjacent
nominal levels (+3 and +4 the same stimulus, in effect): a target's levels then no longer span the
range the study asks about. So a drawn walker is taken only where each level past the walker
achieves (:func:`stimuli.fidelity.reprojection`, the synthesis before the clean-up) at least SAME_M
more than the level below it; those passed over are named with the levels that met. Where fewer
walkers than N keep their levels apart, the rest are drawn from those passed over, and said.
"""
from __future__ import annotations

import numpy as np

from core.commands import CommandError
from synthesis import GaitSpace
from synthesis.levels import level_of_scale

from .fidelity import reprojection
from .population import SAME_M
from .protocol import Protocol


class TargetError(CommandError, ValueError):
    """The protocol's targets cannot be found among the sample walks (the message says which)."""


class AchievedLevels:
    """The level a walker's walk at m achieves (:func:`stimuli.fidelity.reprojection` against the
    walker's own m = 0 walk put back through the space), kept per walker and level for the walk as
    synthesised, so that choosing targets and building their stimuli read each once. synthesise:
    (walk, m) -> Synthesis, the space's by default (a build passes its clip maker's, which keeps them)."""

    def __init__(self, space: GaitSpace, synthesise=None):
        self.space = space
        self.synthesise = synthesise or space.synthesise  # (walk, m) -> Synthesis
        self._own: dict[str, np.ndarray] = {}
        self._read: dict[tuple[str, float], dict] = {}

    def own(self, walk) -> np.ndarray:
        """(K,) the walker's m = 0 walk's scores."""
        if walk.name not in self._own:
            self._own[walk.name] = self.space.scores(self.synthesise(walk, 0.0).motion)
        return self._own[walk.name]

    def kept(self, name: str) -> dict:
        """What was read of walker `name` (for :meth:`keep` in another process)."""
        return {"own": {k: v for k, v in self._own.items() if k == name},
                "read": {k: v for k, v in self._read.items() if k[0] == name}}

    def keep(self, kept: dict) -> None:
        """Take what :meth:`kept` gave in another process."""
        self._own.update(kept["own"])
        self._read.update(kept["read"])

    def read(self, walk, m: float, motion=None) -> dict:
        """reprojection's dict for the walk at m: as synthesised (motion None, kept), or of `motion`."""
        if motion is not None:
            return reprojection(self.space, walk, motion, m, own=self.own(walk))
        key = (walk.name, float(m))
        if key not in self._read:
            self._read[key] = reprojection(self.space, walk, self.synthesise(walk, m).motion, m, own=self.own(walk))
        return self._read[key]


def choose_targets(protocol: Protocol, space: GaitSpace, targets: list[str] | None = None, *,
                   levels_read: AchievedLevels | None = None, met=None, ahead: int = 1) -> tuple[list[str], list[dict]]:
    """(the target walkers, sorted; those passed over as targets, [{walker, why}] in the order drawn).

    targets: names that override the protocol's (taken as they are: nothing is passed over);
    levels_read: where the levels read are kept (a build reads its targets' stimuli through it);
    met: (walks, levels) -> [:func:`levels_met` of each], levels_read's one by one when None (a
    build's reads them in parallel). The walkers are read in the order drawn, as many at once as
    are still wanted, or `ahead` (a build's workers) where more: the same walkers are chosen and
    passed over as when read one by one, those read ahead and not needed left out."""
    names = list(space.names_)
    wanted = targets if targets is not None else protocol.stimuli.targets
    if not isinstance(wanted, int):
        missing = [t for t in wanted if t not in names]
        if missing:
            raise TargetError(f"targets not among the sample walks: {', '.join(missing)}")
        return list(wanted), []
    if wanted > len(names) - protocol.trial.distractors:
        raise TargetError(f"stimuli.targets = {wanted} leaves fewer than trial.distractors = "
                          f"{protocol.trial.distractors} other walkers among {len(names)}")
    # the first draw as before walkers were checked (a set whose walkers all keep their levels apart
    # keeps its targets), then the others in a random order for the ones passed over
    rng = np.random.default_rng(protocol.stimuli.seed)
    first = rng.choice(names, size=wanted, replace=False).tolist()
    order = first + [n for n in rng.permutation(sorted(names)).tolist() if n not in first]
    levels = sorted(m for m in protocol.stimuli.levels if m > 0)
    reader = levels_read or AchievedLevels(space)
    met = met or (lambda walks, levels: [levels_met(reader, w, levels) for w in walks])
    chosen, passed = [], []
    while len(chosen) < wanted and order:
        size = max(wanted - len(chosen), ahead)
        batch, order = order[:size], order[size:]
        for name, why in zip(batch, met([space.walks_[space.names_.index(n)] for n in batch], levels)):
            if len(chosen) == wanted:
                break
            if why:
                passed.append({"walker": name, "why": why})
            else:
                chosen.append(name)
    for p in passed[: wanted - len(chosen)]:  # too few keep their levels apart: say which were taken anyway
        p["why"] += " (taken all the same: too few walkers keep their levels apart)"
        chosen.append(p["walker"])
    return sorted(chosen), passed


def levels_met(reader: AchievedLevels, walk, levels: list[float]) -> str:
    """'' where each level past the walker achieves at least SAME_M more than the one below it (m = 0
    achieves 0); else which adjacent levels met, and at what."""
    got = [(0.0, 0.0)]
    for m in levels:
        rep = reader.read(walk, m)
        got.append((m, level_of_scale(rep["share"]) if "share" in rep else float("nan")))
    met = [f"m = {a:+g} and {b:+g} achieve {x:+.2f} and {y:+.2f}" for (a, x), (b, y) in zip(got, got[1:])
           if not y - x >= SAME_M]
    return "; ".join(met)
