"""Analysis: reads session records (experiment or simulate) and writes the study's report.

study.py computes (`analyze` -> result.AnalysisResult), report.py writes the report files. The
names below are loaded when first used (PEP 562): `analyze --help` does not load pandas and
statsmodels."""
from __future__ import annotations

import importlib

# name -> the submodule that defines it
_WHERE = {"AnalysisError": "study", "AnalysisResult": "result", "analyze": "study", "load_results": "load",
          "write_report": "report"}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
