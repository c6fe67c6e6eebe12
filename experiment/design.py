"""The trial list of a session: every target x level x repetition, in an order drawn from a seed
derived from subject and session, so a session can be rebuilt exactly."""
from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, replace

import numpy as np

from core.trial_schema import as_recorded

from .adaptive import AdaptiveSettings, Choice, choose


@dataclass(frozen=True)
class TrialSpec:
    """One trial as planned.

    trial: 1-based number in the session (practice first); block: 0 for practice, then 1, 2, ...
    separated by breaks; target, m: the target walker and its exaggeration level in the search
    display; distractors: the other walkers shown (m = 0 reconstructions); positions: the walker at
    each display position 0..n-1; target_position: where the target is; phases: start phase in
    [0, 1) of each position's loop; target_phase: start phase of the target shown alone;
    achieved_m: the level the target's stimulus at m achieved (its manifest's ``achieved``; None where
    the set does not say); choice: how an adaptive trial's level was chosen (None: a fixed design's,
    or a practice trial).
    """

    trial: int
    block: int
    practice: bool
    target: str
    m: float | None
    distractors: tuple[str, ...]
    positions: tuple[str, ...]
    target_position: int
    phases: tuple[float, ...]
    target_phase: float
    achieved_m: float | None = None
    choice: Choice | None = None

    def as_dict(self) -> dict:
        """The trial as the sidecar's Design plans it (an adaptive trial's m None: chosen as it starts)."""
        d = asdict(self)
        del d["choice"]
        d["distractors"], d["positions"], d["phases"] = list(self.distractors), list(self.positions), list(self.phases)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrialSpec":
        return cls(int(d["trial"]), int(d["block"]), bool(d["practice"]), d["target"],
                   None if d["m"] is None else float(d["m"]),
                   tuple(d["distractors"]), tuple(d["positions"]), int(d["target_position"]),
                   tuple(float(p) for p in d["phases"]), float(d["target_phase"]),
                   None if d.get("achieved_m") is None else float(d["achieved_m"]))


def session_seed(subject: str, session: str, study: str) -> int:
    """A 63-bit seed from study, subject and session labels (SHA-256), the same on every machine."""
    digest = hashlib.sha256(f"{study}/sub-{subject}/ses-{session}".encode()).digest()
    return int.from_bytes(digest[:8], "big") >> 1


def make_trials(targets: list[str], walkers: list[str], levels: list[float], repetitions: int, *, practice: int,
                distractors: int, break_every: int, seed: int,
                achieved: dict[tuple[str, float], float] | None = None,
                adaptive_trials: int | None = None) -> list[TrialSpec]:
    """The session's trials: `practice` practice trials (random target and level), then every
    target x level x repetition in random order. Distractors are drawn without replacement from
    the walkers other than the target; positions are shuffled. achieved: {(target, m): the level
    its stimulus achieved}, carried into each trial. adaptive_trials: that many main trials instead,
    each target as often as the others (one more for some), their m None (chosen as each starts,
    :class:`LevelChooser`): targets and distractors do not depend on the levels."""
    rng = np.random.default_rng(seed)
    plan = [(t, m) for t in targets for m in levels for _ in range(repetitions)] if adaptive_trials is None else \
        [(targets[i % len(targets)], None) for i in range(adaptive_trials)]
    order = rng.permutation(len(plan))
    chosen = [(targets[rng.integers(len(targets))], levels[rng.integers(len(levels))]) for _ in range(practice)]
    trials = []
    for k, (target, m) in enumerate(chosen + [plan[i] for i in order]):
        others = [w for w in walkers if w != target]
        if len(others) < distractors:
            raise ValueError(f"{len(others)} other walkers cannot give {distractors} distractors")
        picked = [others[i] for i in rng.choice(len(others), size=distractors, replace=False)]
        shown = [target] + picked
        perm = rng.permutation(len(shown))
        positions = tuple(shown[i] for i in perm)
        is_practice = k < practice
        main_index = k - practice
        block = 0 if is_practice else (main_index // break_every + 1 if break_every else 1)
        m = None if m is None else float(m)
        trials.append(TrialSpec(k + 1, block, is_practice, target, m, tuple(picked), positions,
                                positions.index(target), tuple(float(p) for p in rng.random(len(shown))),
                                float(rng.random()), None if m is None else (achieved or {}).get((target, m))))
    return trials


def session_design(protocol, stim, subject: str, session: str) -> tuple[int, list[TrialSpec]]:
    """(seed, trials) of a subject's session: the one trial list run_session, simulate and
    export_online all use. protocol: a stimuli.Protocol; stim: a stimuli.StimulusSet."""
    p = protocol
    seed = session_seed(subject, session, p.study.name)
    adaptive = p.design.kind == "adaptive"
    return seed, make_trials(stim.targets, stim.walkers, p.design.fixed_levels if adaptive else p.stimuli.levels,
                             p.design.repetitions, practice=p.design.practice_trials, distractors=p.trial.distractors,
                             break_every=p.design.break_every, seed=seed, achieved=achieved_levels(stim),
                             adaptive_trials=p.design.trials if adaptive else None)


def achieved_levels(stim) -> dict[tuple[str, float], float]:
    """{(walker, m): the level its stimulus achieved} of a stimuli.StimulusSet's manifest."""
    return {(e["walker"], float(e["m"])): float(e["achieved"]["m"]) for e in stim.manifest["stimuli"]
            if e.get("m") is not None and (e.get("achieved") or {}).get("m") is not None}


def adaptive_settings(protocol) -> AdaptiveSettings:
    """The adaptive design's settings as a protocol gives them (its candidates: the stimuli's levels)."""
    d = protocol.design
    return AdaptiveSettings(levels=tuple(float(m) for m in sorted(protocol.stimuli.levels)),
                            fixed_levels=tuple(float(m) for m in d.fixed_levels), burn_in=d.burn_in,
                            fixed_share=float(d.fixed_share), pick_among=d.pick_among, max_run=d.max_run,
                            draws=d.draws)


class LevelChooser:
    """An adaptive session's levels, each chosen as its trial starts from the main trials recorded
    before it (their m and rt; a resumed session's from its table, records.recorded_levels, so it
    chooses as it would have) and the session's seed (its low 32 bits, as the page takes them)."""

    def __init__(self, settings: AdaptiveSettings, seed: int, achieved: dict,
                 history: list[tuple[float, float | None]] = ()):
        self.settings, self.seed, self.achieved = settings, seed & 0xFFFFFFFF, achieved
        self.history = list(history)  # (m, rt s or None) of each main trial so far, in order

    def spec(self, spec: TrialSpec) -> TrialSpec:
        """The trial with its level chosen (a practice or fixed design's trial as it is)."""
        if spec.m is not None:
            return spec
        c = self.next_choice()
        return replace(spec, m=c.m, achieved_m=self.achieved.get((spec.target, c.m)), choice=c)

    def next_choice(self) -> Choice:
        """The next main trial's level and the posterior that chose it, from the history so far."""
        return choose(self.history, self.seed, self.settings)

    def add(self, row: dict) -> None:
        """A finished trial's row: a main trial's level and RT go into the history."""
        if not row["practice"]:  # as the table holds them: a resumed session reads them from there
            self.history.append((as_recorded(row["m"]), None if row["rt"] is None else as_recorded(row["rt"])))


# a session planned past this long (hours, at the protocol's timing) is refused unless asked for
LONGEST_SESSION_H = 3.0
# the search's length where the protocol sets no timeout (s): a recognition takes 1-3 s
SEARCH_GUESS_S = 3.0


def planned_length(protocol, trials: int) -> float:
    """Hours a session of `trials` trials lasts at the protocol's timing (fixation, target, blank and
    inter-trial times, the search at its timeout or SEARCH_GUESS_S), breaks not counted."""
    t = protocol.trial
    search = min(t.search_timeout_s, SEARCH_GUESS_S) if t.search_timeout_s else SEARCH_GUESS_S
    return trials * (t.fixation_s + t.target_s + t.blank_s + search + t.iti_s) / 3600.0


def check_length(protocol, trials: int, *, long_ok: bool = False) -> None:
    """ValueError naming the trial count and the hours where a session is planned past
    LONGEST_SESSION_H (`long_ok`: --long-session, the lab means it)."""
    hours = planned_length(protocol, trials)
    if hours > LONGEST_SESSION_H and not long_ok:
        raise ValueError(f"the protocol's design gives {trials} trials a session, about {hours:.1f} hours at its "
                         f"timing (over {LONGEST_SESSION_H:g}): fewer levels, targets or repetitions, or "
                         "--long-session to run it as it is")


def level_chooser(protocol, stim, seed: int, history: list[tuple[float, float | None]] = ()) -> LevelChooser | None:
    """An adaptive protocol's LevelChooser for the session of `seed` whose main trials so far were
    `history`; None for a fixed design."""
    if protocol.design.kind != "adaptive":
        return None
    return LevelChooser(adaptive_settings(protocol), seed, achieved_levels(stim), history)
