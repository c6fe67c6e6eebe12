"""Simulated participants: sessions in exactly run_session's format, answered by a model observer."""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.provenance import stamp
from core.trial_schema import session_paths, trial_row
from experiment.dataset import DatasetSource, prepare_dataset
from experiment.design import level_chooser, session_design
from experiment.locks import LOCKS, hold, session_lock
from experiment.participants import add_participant, remove_simulated_participants, session_is_simulated
from experiment.record_errors import RecordError
from experiment.records import end_session, run_entry, session_sidecar, write_session
from observers import ModelParticipant, ObserverParams
from stimuli import Protocol, StimulusSet


@dataclass
class Simulator:
    """A protocol and a model participant, ready to answer a subject's trials."""

    stim: StimulusSet
    protocol: Protocol
    params: ObserverParams
    participant: ModelParticipant

    @classmethod
    def create(cls, stim: StimulusSet, protocol: Protocol, params: ObserverParams) -> "Simulator":
        return cls(stim, protocol, params, ModelParticipant.create(stim, protocol, params))

    def trials(self, subject: str, session: str = "1"):
        return session_design(self.protocol, self.stim, subject, session)

    def answer(self, specs, rng: np.random.Generator) -> dict:
        """Responses to a list of TrialSpec, vectorised over trials."""
        return self.participant.answer(specs, rng)


def write_sessions(sim: Simulator, subjects: int, seed: int, out: Path, *, force: bool = False,
                   prefix: str = "sim") -> list[Path]:
    """`subjects` simulated sessions sub-<prefix>01.., ses-1, in run_session's files and columns.

    Subject k's responses come from its own child of the seed, so adding subjects does not change
    the earlier ones. Existing simulated sessions are refused unless force=True, which also removes
    the simulated participants sub-<prefix>* of an earlier run that this one does not write. Whether
    a session is simulated is what its own records say (sidecar, table, participants.tsv): a
    person's session is never replaced or deleted, whatever its label, and records that disagree
    are refused. Runs into one folder take turns (the second waits); each session is written whole
    (:func:`experiment.records.write_session`) under its lock.
    """
    out = Path(out)
    streams = np.random.SeedSequence(seed).spawn(subjects)
    prepare_dataset(out, DatasetSource.of(sim.protocol, sim.stim))
    with hold(out / LOCKS / "simulate.lock", f"simulated sessions into {out}", wait=True):
        names = [f"{prefix}{k + 1:02d}" for k in range(subjects)]
        # only labels simulate makes (the prefix and digits): a person's sub-simon is no simulated sub-sim01
        stale = sorted(p.name.removeprefix("sub-") for p in out.glob(f"sub-{prefix}*") if p.is_dir()
                       and re.fullmatch(rf"{re.escape(prefix)}\d+", p.name.removeprefix("sub-"))
                       and p.name.removeprefix("sub-") not in names)
        for subject in names + stale:
            said = session_is_simulated(out, subject, "1")
            if said is False:
                raise RecordError(f"{out}/sub-{subject}/ses-1 is a person's session (its records say so); "
                                  f"simulate never "
                                  f"replaces one: choose another --out, or simulated labels that are free")
            if said and not force:
                raise RecordError(f"{out} has simulated sessions (sub-{subject}); pass --force to replace them")
        remove_simulated_participants(out,
                                      stale)  # a --force run with fewer subjects leaves none of the last run's behind
        written = []
        for k, subject in enumerate(names):
            trial_seed, specs = sim.trials(subject)
            rows = session_rows(sim, specs, trial_seed, np.random.default_rng(streams[k]))
            started = stamp()
            meta = session_sidecar(sim.protocol, sim.stim, trial_seed, specs, simulated=True,
                                   Observer=sim.params.model_dump(),
                                   ObserverSeed=seed, ObserverStream=k, StartTime=started,
                                   Runs=[run_entry(started, {"Mode": "simulated"}, "completed", started,
                                                   first_trial=1)])
            end_session(meta, len(rows), "incomplete", started)
            with session_lock(out, subject, "1"):
                write_session(out, subject, "1", rows, meta=meta)
                add_participant(out, subject, True)
            written.append(session_paths(out, subject, "1")[0])
        return written


def session_rows(sim: Simulator, specs: list, seed: int, rng: np.random.Generator) -> list[dict]:
    """The rows of one simulated session: answered all at once, or for an adaptive design trial by
    trial, each level chosen from the answers before it as run_session chooses it."""
    tr = sim.protocol.trial
    levels = level_chooser(sim.protocol, sim.stim, seed)
    res = sim.answer(specs, rng) if levels is None else None
    rows, clock = [], 0.0
    for j, s in enumerate(specs):
        if levels is not None:
            s = levels.spec(s)
            res, j = sim.answer([s], rng), 0
        clock += tr.fixation_s + tr.target_s + tr.blank_s
        n = int(res["n_clicks"][j])
        clicks = [[float(res["click_times"][j, c]), int(res["order"][j, c])] for c in range(n)]
        rows.append(trial_row(s, rt=float(res["rt"][j]), correct=bool(res["correct"][j]), clicks=clicks,
                              onset_time=round(clock, 6), speed=1.0, dropped_frames=0, max_frame_interval_ms=0.0,
                              timed_out=False, click_clock="simulated", frame_timing="simulated", simulated=True))
        if levels is not None:
            levels.add(rows[-1])
        clock += float(res["rt"][j]) + tr.iti_s
    return rows
