"""Analysis: reads session records (experiment or simulate) and writes the study's report."""
from .load import load_results
from .report import AnalysisError, analyze, write_report

__all__ = ["AnalysisError", "analyze", "load_results", "write_report"]
