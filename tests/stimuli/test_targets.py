"""`targets = N` draws walkers whose levels stay distinct (stimuli/targets.py), and names those passed
over; the levels each achieved are read back here through the space, apart from the rule's code."""
import numpy as np
import pytest

import stimuli.targets as targets_module
from stimuli.targets import TargetError, choose_targets


def _achieved(space, name: str, m: float) -> float:
    walk = space.walks_[space.names_.index(name)]
    own = space.scores(space.exaggerate(walk, 0.0))
    back = space.scores(space.exaggerate(walk, m))
    return 4.0 * (float(own @ back / (own @ own)) - 1.0)


class Gaps(dict):
    """Per walker, the least step between its levels 0, 2 and 4 as achieved, computed when asked."""

    def __init__(self, space):
        super().__init__()
        self.space = space

    def __missing__(self, name):
        two, four = (_achieved(self.space, name, m) for m in (2.0, 4.0))
        self[name] = min(two, four - two)
        return self[name]


def test_walkers_whose_levels_meet_are_passed_over_and_named(demo_space, demo_protocol, monkeypatch):
    protocol = demo_protocol.model_copy(update={"stimuli": demo_protocol.stimuli.model_copy(
        update={"targets": 4, "levels": [0.0, 2.0, 4.0]})})
    plain, passed = choose_targets(protocol, demo_space)
    assert len(plain) == 4 and passed == []  # the demo walkers' levels stay apart
    # a stricter rule: each level must achieve 1.6 more than the one below
    gaps = Gaps(demo_space)
    strict = float(np.median([gaps[n] for n in demo_space.names_[:7]]))
    monkeypatch.setattr(targets_module, "SAME_M", strict)
    chosen, passed = choose_targets(protocol, demo_space)
    assert len(chosen) == 4 and passed
    for p in passed:
        assert gaps[p["walker"]] < strict + 1e-6 and "achieve" in p["why"], p
    for name in chosen:
        if not any(p["walker"] == name for p in passed):
            assert gaps[name] >= strict - 1e-6, name
    assert choose_targets(protocol, demo_space) == (chosen, passed)  # the protocol's seed: the same draw
    # walkers read ahead (a build reads as many at once as it has workers): the same choice, those read
    # and not needed left out
    reader = targets_module.AchievedLevels(demo_space)
    for ahead in (3, 7):
        asked = []
        met = lambda walks, levels: asked.extend(w.name for w in walks) or [
            targets_module.levels_met(reader, w, levels) for w in walks]
        assert choose_targets(protocol, demo_space, levels_read=reader, met=met, ahead=ahead) == (chosen, passed)
        assert set(chosen) | {p["walker"] for p in passed} <= set(asked) and len(asked) >= ahead


def test_named_targets_are_taken_as_given(demo_space, demo_protocol):
    names = demo_space.names_[:2]
    assert choose_targets(demo_protocol, demo_space, names) == (names, [])
    with pytest.raises(TargetError, match="not among the sample walks: nobody"):
        choose_targets(demo_protocol, demo_space, ["nobody"])
