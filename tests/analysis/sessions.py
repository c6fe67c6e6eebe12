"""Writing session files of a known RT curve, in run_session's format."""
from __future__ import annotations

import json

import numpy as np

from core.trial_schema import ADAPTIVE_COLUMNS, NAMES, session_paths
from experiment.records import TrialLog

M0 = 0.821898
LEVELS = [float(m) for m in range(-4, 5)]


def curve(m):
    """A quartic whose only minimum is at M0: RT = 1.2 + 0.1 (m - M0)^2 + 0.005 (m - M0)^4 seconds."""
    d = np.asarray(m) - M0
    return 1.2 + 0.1 * d ** 2 + 0.005 * d ** 4


def write_session(results, subject, rts_by_level, levels=LEVELS, session="1", correct=None, practice=1,
                  simulated=False, planned_levels=None, study=None, achieved=None):
    """achieved: m -> the level the stimuli at m achieved (the rows' achieved_m; None: n/a)."""
    tsv, sidecar = session_paths(results, subject, session)
    tsv.parent.mkdir(parents=True, exist_ok=True)
    log = TrialLog(tsv)
    trial = 0
    for k in range(practice):
        trial += 1
        log.append(_row(subject, session, trial, levels[0], 5.0, True, True, simulated, achieved))
    for m, rts in zip(levels, rts_by_level):
        for j, rt in enumerate(rts):
            trial += 1
            ok = True if correct is None else bool(correct(m, j))
            log.append(_row(subject, session, trial, m, float(rt), ok, False, simulated, achieved))
    log.close()
    planned = planned_levels or levels
    meta = {"ProtocolSettings": {"stimuli": {"levels": planned}}, "Status": "completed",
            "Design": {"Trials": [{}] * trial}, "simulated": simulated}
    if study is not None:  # (protocol settings hash, stimulus manifest hash)
        meta.update(ProtocolSettingsSHA256=study[0], StimulusManifestSHA256=study[1])
    sidecar.write_text(json.dumps(meta))
    return tsv


def _clock(subject, session):
    """Where a session's clock stood at its start: each session's own, as on a real machine (two
    sessions with identical rows are copies of one, and analyze reads neither)."""
    return 100.0 + sum(ord(c) * 31 ** k for k, c in enumerate(f"{subject}/{session}")) % 100000 / 7.0


def _row(subject, session, trial, m, rt, correct, practice, simulated, achieved=None):
    r = {c: 0 for c in NAMES}
    r.update(dict.fromkeys(ADAPTIVE_COLUMNS))  # a fixed design's rows
    r["achieved_m"] = None if achieved is None else float(achieved(m))
    r.update(trial=trial, speed=1.0, block=0 if practice else 1, practice=practice,
             target="w1", m=float(m), distractors=["w2", "w3", "w4", "w5", "w6"],
             positions=["w1", "w2", "w3", "w4", "w5", "w6"], target_position=0, rt=rt, correct=correct,
             n_clicks=1 if correct else 2, clicks=[[rt, 0]] if correct else [[rt / 2, 1], [rt, 0]],
             onset_time=_clock(subject, session) + trial, dropped_frames=0,
             max_frame_interval_ms=16.7, timed_out=False, click_clock="x-server", frame_timing="frames",
             simulated=simulated)
    if rt is None or not np.isfinite(rt):  # timed out: no click on the target
        r.update(rt=None, correct=False, n_clicks=1, clicks=[[20.0, 2]], timed_out=True)
    return r
