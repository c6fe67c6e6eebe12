"""Simulated participants: sessions in exactly run_session's format, answered by a model observer."""
from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import synthesis
from experiment.design import make_trials, session_seed
from experiment.records import COLUMNS, TASK, RecordError, TrialLog, session_paths, write_json_atomic
from stimuli import Protocol, StimulusSet
from stimuli.protocol import protocol_hash

from observers import ModelParticipant, ObserverParams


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
        p = self.protocol
        seed = session_seed(subject, session, p.study.name)
        return seed, make_trials(self.stim.targets, self.stim.walkers, p.stimuli.levels, p.design.repetitions,
                                 p.design.practice_trials, p.trial.distractors, p.design.break_every, seed)

    def answer(self, specs, rng: np.random.Generator) -> dict:
        """Responses to a list of TrialSpec, vectorised over trials."""
        return self.participant.answer(specs, rng)


def _stamp() -> str:
    return dt.datetime.now(dt.timezone.utc).astimezone().isoformat(timespec="seconds")


def write_sessions(sim: Simulator, subjects: int, seed: int, out: Path, force: bool = False,
                   prefix: str = "sim") -> list[Path]:
    """`subjects` simulated sessions sub-<prefix>01.., ses-1, in run_session's files and columns.

    Subject k's responses come from its own child of the seed, so adding subjects does not change
    the earlier ones. Existing session files are refused unless force=True.
    """
    out = Path(out)
    streams = np.random.SeedSequence(seed).spawn(subjects)
    written = []
    p, tr = sim.protocol, sim.protocol.trial
    for k in range(subjects):
        subject = f"{prefix}{k + 1:02d}"
        tsv, sidecar = session_paths(out, subject, "1")
        if tsv.exists() and not force:
            raise RecordError(f"{tsv} exists; pass --force to replace simulated sessions")
        tsv.parent.mkdir(parents=True, exist_ok=True)
        if tsv.exists():
            tsv.unlink()
        trial_seed, specs = sim.trials(subject)
        res = sim.answer(specs, np.random.default_rng(streams[k]))
        log = TrialLog(tsv)
        clock = 0.0
        for j, s in enumerate(specs):
            clock += tr.fixation_s + tr.target_s + tr.blank_s
            n = int(res["n_clicks"][j])
            clicks = [[round(float(res["click_times"][j, c]), 6), int(res["order"][j, c])] for c in range(n)]
            log.append({"subject": subject, "session": "1", "trial": s.trial, "block": s.block, "practice": s.practice,
                        "target": s.target, "m": s.m, "distractors": list(s.distractors), "positions": list(s.positions),
                        "target_position": s.target_position, "rt": float(res["rt"][j]), "correct": bool(res["correct"][j]),
                        "n_clicks": n, "clicks": clicks, "onset_time": round(clock, 6), "dropped_frames": 0,
                        "max_frame_interval_ms": 0.0, "timed_out": False, "click_clock": "simulated", "simulated": True})
            clock += float(res["rt"][j]) + tr.iti_s
        log.close()
        write_json_atomic(sidecar, {
            "TaskName": TASK, "Software": {"name": "gait-exaggeration", "version": synthesis.__version__},
            "Protocol": p.path, "ProtocolSHA256": p.sha256, "ProtocolSettingsSHA256": protocol_hash(p),
            "ProtocolSettings": p.content(), "StimulusSet": str(sim.stim.path),
            "StimulusManifestSHA256": sim.stim.manifest_sha256(), "Seed": trial_seed,
            "SeedFrom": "SHA-256 of '<study>/sub-<subject>/ses-<session>', first 63 bits",
            "Design": {"Trials": [s.as_dict() for s in specs]}, "simulated": True,
            "Observer": sim.params.model_dump(), "ObserverSeed": seed, "ObserverStream": k,
            "Status": "completed", "StartTime": _stamp(), "EndTime": _stamp(), "TrialsFinished": len(specs),
            "Columns": {c: {"Description": d} for c, d in COLUMNS.items()},
        })
        written.append(tsv)
    return written
