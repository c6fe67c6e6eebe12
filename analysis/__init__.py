"""Analysis: reads session records (experiment or simulate) and writes the study's report.

study.py computes (`analyze` -> result.AnalysisResult), render.py writes the report files."""
from .load import load_results
from .report import write_report
from .result import AnalysisResult
from .study import AnalysisError, analyze

__all__ = ["AnalysisError", "AnalysisResult", "analyze", "load_results", "write_report"]
