"""Writes tests/experiment/adaptive_vectors.json: histories, seeds and settings with the choice
experiment.adaptive makes for each, which the page's adaptive.js must make too
(tests/experiment/adaptive.test.js). Run it again only where the algorithm's version changes:
python -m tests.experiment.make_adaptive_vectors
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from experiment.adaptive import VERSION, AdaptiveSettings, choose

HERE = Path(__file__).resolve().parent
TRUTHS = {  # ln RT's curve in m: a lowest point inside, none (flat), fastest at +4, not a quartic
    "inside": lambda m: math.log(1.6) + 0.03 * (m - 0.8) ** 2,
    "flat": lambda m: math.log(1.8),
    "edge": lambda m: math.log(2.0) - 0.06 * m,
    "v-shaped": lambda m: math.log(1.5) + 0.08 * abs(m + 1.0),
}


def session(truth, seed: int, settings: AdaptiveSettings, trials: int, rng, *, missing: float = 0.0) -> list:
    """A session's history run by the chooser on a simulated participant (ln RT around the truth)."""
    history = []
    for _ in range(trials):
        m = choose(history, seed, settings).m
        rt = None if rng.random() < missing else float(math.exp(truth(m) + rng.normal(0.0, 0.3)))
        history.append((m, rt))
    return history


def cases() -> list[dict]:
    rng = np.random.default_rng(47)
    default = AdaptiveSettings()
    plain = replace(default, draws=64)
    variants = [("default", default), ("64 draws", plain),
                ("no fixed share, pick the best", replace(plain, fixed_share=0.0, pick_among=1, burn_in=0)),
                ("half fixed, long burn-in", replace(plain, fixed_share=0.5, burn_in=12, max_run=1))]
    out = []
    for (label, settings), seed in zip(variants, (0, 4294967295, 123456789, 2718281828)):
        for name, truth in TRUTHS.items():
            history = session(truth, seed, settings, 40, rng, missing=0.1 if name == "flat" else 0.0)
            for k in (0, 5, 9, 10, 11, 12, 25, 40):
                c = choose(history[:k], seed, settings)
                out.append({"case": f"{label}, {name}, {k} trials", "seed": seed, "settings": settings.as_dict(),
                            "history": [list(h) for h in history[:k]], "choice": asdict(c)})
    repeated = [(2.75, 1.3), (2.75, 1.2)] * 1
    history = session(TRUTHS["inside"], 99, plain, 20, rng) + repeated
    out.append({"case": "a level chosen twice running is not chosen a third time", "seed": 99,
                "settings": plain.as_dict(), "history": [list(h) for h in history],
                "choice": asdict(choose(history, 99, plain))})
    return out


def main() -> None:
    path = HERE / "adaptive_vectors.json"
    lines = ",\n".join(json.dumps(c) for c in cases())  # a case a line: a change shows as the cases it changed
    path.write_text(f'{{"algorithm_version": {VERSION}, "cases": [\n{lines}\n]}}\n')
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
