"""The experiment: shows a stimulus set and records responses (run_session).

Reads stimulus sets through :mod:`stimuli` and writes BIDS-style session files (:mod:`experiment.records`).
"""
