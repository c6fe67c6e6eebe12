"""Analysis: reads session records (experiment or simulate) and writes the study's report.

study.py computes (`analyze` -> result.AnalysisResult), report.py writes the report files. The
names below are loaded when first used (PEP 562): `analyze --help` does not load pandas and
statsmodels."""
from __future__ import annotations

from core.lazy import exports

# name -> the submodule that defines it
_WHERE = {"AnalysisError": "study", "AnalysisResult": "result", "analyze": "study", "load_results": "load",
          "write_report": "report"}

__all__, __getattr__, __dir__ = exports(__name__, _WHERE)
