"""How the report words what it says, in report.md and on the figures alike: a number, what the
fitted sessions are, and the one measured claim it quotes."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .result import AnalysisResult

FORMATS = ("md", "json", "csv", "png", "pdf")  # the report's files, by kind


def fmt(x, digits: int = 4) -> str:
    """How report.md writes a number (report.json keeps full precision)."""
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}f}"


def data_label(r: "AnalysisResult | dict") -> str:
    """What the fitted sessions are, in words, for the report's first line and figure titles."""
    r = r if isinstance(r, dict) else r.as_dict()
    if r["data"] == "human":
        return ""
    who = f"model observer{'s' if len(r['observers']) != 1 else ''} {', '.join(r['observers']) or '(unnamed)'}"
    if r["data"] == "simulated":
        return f"SIMULATED DATA: every session was answered by the {who}, not by people."
    return f"HUMAN AND SIMULATED DATA: the fit includes sessions answered by the {who}."


# what the set's coverage was measured to be (STATISTICS.md, benchmarks/stat_coverage.py): the one figure
# the report quotes
MEASURED_COVERAGE = 94  # per cent, the lowest cell of STATISTICS.md's table
COVERAGE = (f"it held the truth in {MEASURED_COVERAGE} % or more of studies with a known truth, on curves that are "
            "not quartics, 5 to 40 subjects: STATISTICS.md")
