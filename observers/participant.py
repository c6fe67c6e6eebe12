"""A model participant: a stimulus set, the protocol's view and response mode, and an observer."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stimuli import Protocol, StimulusSet

from .features import Features, stimulus_features
from .models import Observer, ObserverParams, respond


@dataclass
class ModelParticipant:
    """Answers trials from what the figures show.

    A trial is anything with the fields of `experiment.design.TrialSpec` that matter here:
    target (walker), m (level), positions (the walker at each display position) and
    target_position.
    """

    stim: StimulusSet
    params: ObserverParams
    until_correct: bool
    features: Features
    observer: Observer

    @classmethod
    def create(cls, stim: StimulusSet, protocol: Protocol, params: ObserverParams) -> "ModelParticipant":
        missing = [m for m in protocol.stimuli.levels if m not in stim.levels]
        if missing:
            raise ValueError(f"the stimulus set {stim.path} has no stimuli at m = {missing} that the protocol asks for")
        feats = stimulus_features(stim, protocol.display.view_azimuth_deg)
        zero = [feats.index[(w, 0.0)] for w in stim.walkers]
        return cls(stim, params, protocol.trial.response == "until_correct", feats, Observer(feats, params, zero))

    def answer(self, specs, rng: np.random.Generator) -> dict:
        """Responses to a list of trials, vectorised over trials (see :func:`observers.models.respond`):
        order, n_clicks, click_times (s from the search display's onset), rt, correct."""
        idx = self.features.index
        target = np.array([idx[(s.target, None)] for s in specs])
        figures = np.array([[idx[(w, s.m if w == s.target else 0.0)] for w in s.positions] for s in specs])
        cols = np.array([s.target_position for s in specs])
        scores = self.observer.score(target, figures, rng)
        return respond(scores, cols, self.params, self.observer.unit, until_correct=self.until_correct, rng=rng)
