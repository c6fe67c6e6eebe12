"""Simulated participants and power analysis, on top of the chain: reads stimulus sets, writes
sessions in run_session's format, reuses the analysis statistics."""
