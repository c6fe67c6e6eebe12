"""Each session's data quality, as the report shows it: accuracy against chance, timeouts, frames
the display dropped. A session whose first clicks find the target no more often than chance (one
figure in six) is named; it is fitted like the others, and left out only by the experimenter's
`--exclude` (STATISTICS.md: no automatic exclusion rule is applied to a participant's data)."""
from __future__ import annotations

import pandas as pd
from scipy.stats import binomtest

# a session's accuracy is at chance when a one-sided binomial test against chance has p above this
CHANCE_ALPHA = 0.05


def session_quality(trials: pd.DataFrame) -> list[dict]:
    """Per session of the main trials (rows with subject, session, correct, timed_out, positions,
    dropped_frames): {subject, session, trials, correct, accuracy, chance, p_above_chance,
    at_chance, timed_out, dropped_frames}; chance is one over the figures a search shows."""
    main = trials[~trials["practice"].astype(bool)]
    out = []
    for (subject, session), rows in main.groupby(["subject", "session"], sort=True):
        figures = rows["positions"].map(_count).median() if "positions" in rows else 6
        chance = 1.0 / max(float(figures), 1.0)
        n, k = int(len(rows)), int(rows["correct"].astype(bool).sum())
        p = float(binomtest(k, n, chance, alternative="greater").pvalue) if n else 1.0
        dropped = pd.to_numeric(rows.get("dropped_frames"), errors="coerce") if "dropped_frames" in rows else None
        out.append({"subject": str(subject), "session": str(session), "trials": n, "correct": k,
                    "accuracy": round(k / n, 4) if n else None, "chance": round(chance, 4),
                    "p_above_chance": round(p, 6), "at_chance": bool(p > CHANCE_ALPHA),
                    "timed_out": int(rows["timed_out"].astype(bool).sum()) if "timed_out" in rows else 0,
                    "dropped_frames": int(dropped.fillna(0).sum()) if dropped is not None else 0})
    return out


def _count(cell) -> int:
    """The figures a trial showed, from its positions cell (a JSON list, or the list itself)."""
    if isinstance(cell, str):
        import json
        try:
            cell = json.loads(cell)
        except ValueError:
            return 6
    return len(cell) if isinstance(cell, list) else 6


def markdown(quality: list[dict]) -> list[str]:
    """report.md's section on the sessions' data quality."""
    if not quality:
        return []
    lines = ["## Data quality per session", "",
             "Accuracy is the share of main trials whose first click was on the target, against chance (one figure "
             f"of those shown) by a one-sided binomial test; a session with p > {CHANCE_ALPHA:g} is at chance. It is "
             "fitted like the others: `--exclude sub-XX/ses-Y` leaves it out.", "",
             "| session | main trials | accuracy | chance | p (above chance) | timed out | dropped frames |",
             "|---|---|---|---|---|---|---|"]
    for q in quality:
        flag = " **at chance**" if q["at_chance"] else ""
        lines.append(f"| sub-{q['subject']}/ses-{q['session']}{flag} | {q['trials']} | {q['accuracy']:.2f} | "
                     f"{q['chance']:.2f} | {q['p_above_chance']:.3g} | {q['timed_out']} | {q['dropped_frames']} |")
    return lines + [""]
