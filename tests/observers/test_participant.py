"""The model participant answers from the stimuli: no optimum is written into the code that
produces responses, and observers with different codes give different best levels on the same set."""
import re

import numpy as np

from analysis.stats import fit_polynomial
from experiment.design import make_trials
from observers import ModelParticipant, ObserverParams

from ..conftest import ROOT

RESPONSE_CODE = ["experiment/autopilot.py", "observers/features.py", "observers/models.py",
                 "observers/participant.py", "simulation/sessions.py"]


def test_no_fixed_optimum_in_the_code_that_produces_responses():
    for rel in RESPONSE_CODE:
        text = (ROOT / rel).read_text()
        assert not re.search(r"0\.82|0\.8219", text), f"{rel} holds the paper's optimum"


def _best_m(stim, protocol, params, subjects=12):
    participant = ModelParticipant.create(stim, protocol, params)
    rng = np.random.default_rng(5)
    levels = np.array(protocol.stimuli.levels)
    sums, counts = np.zeros(len(levels)), np.zeros(len(levels))
    for k in range(subjects):
        specs = make_trials(stim.targets, stim.walkers, list(levels), 4, practice=0,
                            distractors=protocol.trial.distractors, break_every=0, seed=100 + k)
        res = participant.answer(specs, rng)
        m = np.array([s.m for s in specs])
        for j, lvl in enumerate(levels):
            sel = m == lvl  # the time to find the target, first click right or wrong (until correct)
            sums[j] += res["rt"][sel].sum()
            counts[j] += sel.sum()
    return fit_polynomial(levels, sums / counts, 4).best_m


def test_two_observers_give_different_best_levels_from_the_same_stimuli(demo_set, demo_protocol):
    template = _best_m(demo_set, demo_protocol, ObserverParams(observer="template"))
    norm = _best_m(demo_set, demo_protocol, ObserverParams(observer="norm"))
    print(f"best m on the demo set: template observer {template:.2f}, norm observer {norm:.2f}")
    assert abs(template - norm) > 1.0
