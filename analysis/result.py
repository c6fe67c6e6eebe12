"""The study's answer as typed data: what `analyze` returns and the renderers read.

`AnalysisResult.as_dict()` is report.json: the same names, nested the same way. Times in seconds,
levels m unitless.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from .stats import PolyFit


@dataclass
class Inputs:
    """folder: the results folder; files: session TSVs read; notes: what was adjusted or left out,
    in words; skipped: [{file, reason}] files not used; excluded: --exclude items applied;
    origins: how many of the fitted sessions were recorded where (lab: run_session, online: a
    browser through import_online, simulate)."""

    folder: str
    files: list[str]
    notes: list[str]
    skipped: list[dict]
    excluded: list[str]
    origins: dict = field(default_factory=dict)  # sessions fitted per origin: lab, online, simulate, unknown


@dataclass
class Levels:
    """tested: the levels the fit uses; planned: the protocols' levels; missing: planned, with no
    main trial at all; dropped: levels with data the fit leaves out ({m, correct_trials, subjects, why},
    analysis/inference.py: usable_levels); scale: which m the fit's levels are, "nominal" (what each
    trial asked for) or "achieved" (what its stimuli achieved, `--level achieved`); achieved: per
    nominal level, what its targets' stimuli achieved ({nominal, median, low, high, targets}; []
    where the records do not say)."""

    tested: list[float]
    planned: list[float]
    missing: list[float]
    dropped: list[dict] = field(default_factory=list)
    scale: str = "nominal"
    achieved: list[dict] = field(default_factory=list)


@dataclass
class LevelMean:
    """One level with main trials: mean RT (s) of correct first clicks and its SE, over subject means
    (over trials for one subject), n_subjects and n_trials holding them; the same for all trials with
    an RT; accuracy of the first click and its SE; the level's main trials counted from the rows
    (n_main = n_correct + n_wrong + n_timed_out: first click on the target, elsewhere, no click on it
    in time); fitted: whether the fit uses the level (else analysis/inference.py: usable_levels says
    why). None where a figure cannot be computed."""

    m: float
    mean_rt: float | None
    se: float | None
    n_subjects: int
    n_trials: int
    mean_rt_all: float | None
    se_all: float | None
    accuracy: float | None
    accuracy_se: float | None
    n_main: int = 0
    n_correct: int = 0
    n_wrong: int = 0
    n_timed_out: int = 0
    fitted: bool = True


@dataclass
class DegreeFit:
    """A polynomial of one degree on the level means; aic/bic None when saturated (not ranked)."""

    degree: int
    aic: float | None
    bic: float | None
    r2: float
    saturated: bool
    loo_rmse_s: float
    best_m: float


@dataclass
class AnalysisResult:
    """Everything the report says. data: 'human', 'simulated' or 'human and simulated' (what the fit
    used); observers: the model observers of the simulated sessions; cleaning: rule, bounds and
    counts; effect: the test of an m effect; answer: the best m the study names (None without
    evidence, with why), its confidence set and the digits they are worth; per_subject: each
    subject's own lowest point and its confidence set; subjects_differ: the test of whether subjects
    differ in how RT depends on m; method: how the curve was fitted, "level means" (the paper's, a
    weighted polynomial through the levels' grand means) or "subject curves" (the mean of each
    subject's own curve, where sessions ran the adaptive design); bootstrap: the lowest point's
    confidence set in full, and the RT
    differences at it (None for a saturated fit); mixed_model: the MixedLM check."""

    data: str
    input: Inputs
    subjects: list[str]
    sessions: int
    simulated_sessions: int
    sessions_found: int
    simulated_sessions_found: int
    observers: list[str]
    cleaning: dict
    levels: Levels
    effect: dict
    answer: dict
    per_subject: list[dict]
    subjects_differ: dict
    per_level: list[LevelMean]
    quartic: PolyFit
    quartic_all_trials: PolyFit
    bootstrap: dict | None
    mixed_model: dict
    model_comparison: list[DegreeFit]
    best_degree_by_aic: int | None
    paper_best_m: float
    summary_table: list[dict]
    session_quality: list[dict] = field(default_factory=list)  # analysis/quality.py: per session
    method: str = "level means"  # or "subject curves" (analysis/curves.py), where sessions ran the adaptive design

    def as_dict(self) -> dict:
        """report.json's content."""
        return asdict(self)


def finite_or_none(x) -> float | None:
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)
