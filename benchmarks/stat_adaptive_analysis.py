"""Does the adaptive design pay, measured through `analyze`? (issue 47, STATISTICS.md)

    python benchmarks/stat_adaptive_analysis.py [--pool 500] [--studies 400] [--subjects 10,20]
                                                [--sessions FILE] [--only TEXT]

The simulated participants are benchmarks/stat_adaptive.py's (its own generator, not the model
observers and not the chooser's model: no quartic, each participant with their own intercept, noise,
depth and lowest point; six scenarios), each run through every design for 144 main trials, with the
same noise at trial k in every design: the paper's nine levels x 16, the 33 levels 0.25 apart shown
alike, the adaptive design as shipped and without its safeguards, and Kiefer-Wolfowitz stochastic
approximation. A pool of `--pool` participants per scenario is run once (kept in --sessions, so the
analysis can be rerun on the same sessions); each study is `--subjects` participants drawn from the
pool without replacement, its sessions cut to their first 72, 100 or 144 main trials for the
adaptive designs, and goes through `analysis.stats.estimate` as `analyze` takes it: by each
subject's own curve (as analyze fits adaptive sessions), and the paper's design also by its level
means (as analyze fits it). Kiefer-Wolfowitz has no curve to fit (its trials sit on two nearby
levels): its own estimate, the participants' last iterates, their mean and t interval.

The truth is the lowest point on [-4, 4] of the pool's true mean RT curve (each participant's
expected RT at m without outliers or practice, averaged over the pool): the true curve's argmin, not
a fit through it. Printed (Markdown): per scenario, design and analysis, study size and trials a
session, how often an m effect is found, how often the 95 % set covers the truth (Clopper-Pearson
95 % limits), its median width, the median error of the best m, and how often the set lies inside
the range (for flat and edge truths, a false inside call).
"""
from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from stat_adaptive import GRID, _clopper_pearson, participant, run_arm  # noqa: E402

from core.jobs import map_jobs  # noqa: E402

SCENARIOS = ("inside", "V-shaped", "edge", "flat", "outliers", "practice")
ARMS = ("adaptive", "adaptive, no safeguards", "paper 9 x 16", "fine, even", "Kiefer-Wolfowitz")
TRIALS = 144
# (design, analysis, main trials a session): the adaptive designs cut short too, to find the trials at
# which they are as narrow as the paper design at 144
CELLS = [("paper 9 x 16", "level means", 144), ("paper 9 x 16", "subject curves", 144),
         ("fine, even", "subject curves", 144)] + \
    [(arm, "subject curves", n) for arm in ("adaptive", "adaptive, no safeguards") for n in (72, 100, 144)] + \
    [("Kiefer-Wolfowitz", "final iterates", 144)]


def session(item: tuple[str, int, dict | None]) -> dict:
    """One participant of a scenario: their true mean RT curve on GRID (s) and each arm's trials
    (those `had` holds already kept)."""
    scenario, seed, had = item
    p = participant(scenario, np.random.default_rng([17, list(SCENARIOS).index(scenario), seed]))
    curve = np.exp(p.base + p.sd ** 2 / 2 + p.curve(GRID))  # E[RT | m] without outliers or practice
    arms = dict(had["arms"]) if had else {}
    for arm in ARMS:
        if arm not in arms:
            arms[arm] = np.array(run_arm(arm, p, trials=TRIALS), dtype=float)
    return {"curve": curve[::10].astype(np.float32), "arms": arms}


def pool(scenarios, size: int, path: Path | None, jobs: int) -> dict:
    have = pickle.loads(path.read_bytes()) if path is not None and path.exists() else {}
    for scenario in scenarios:
        old = have.get(scenario, [])
        if len(old) < size or any(set(s["arms"]) != set(ARMS) for s in old):
            have[scenario] = map_jobs(session, [(scenario, i, old[i] if i < len(old) else None) for i in range(size)],
                                      n_jobs=jobs)
            print(f"{scenario}: {size} sessions", file=sys.stderr, flush=True)
            if path is not None:
                path.write_bytes(pickle.dumps(have))
    return have


def trials_of(sessions: list[dict], arm: str, trials: int) -> pd.DataFrame:
    rows = []
    for i, s in enumerate(sessions):
        h = s["arms"][arm][:trials]
        rows.append(pd.DataFrame({"subject": f"s{i:03d}", "m": h[:, 0], "rt": h[:, 1], "correct": True,
                                  "practice": False, "trial": np.arange(len(h))}))
    return pd.concat(rows, ignore_index=True)


def study(item):
    from analysis.stats import estimate
    sessions, arm, method, trials, seed = item
    if method == "final iterates":
        return _final_iterates(sessions, arm, trials)
    est = estimate(trials_of(sessions, arm, trials), n_boot=200, rng=np.random.default_rng(seed), method=method)
    b = est.bootstrap
    return {"effect": bool(est.effect.get("evidence")), "best": est.fit.best_m,
            "lo": None if b is None else b["ci_low"], "hi": None if b is None else b["ci_high"]}


def _final_iterates(sessions: list[dict], arm: str, trials: int) -> dict:
    """Kiefer-Wolfowitz's own group estimate: each participant's last iterate (the midpoint of its
    last pair of levels), their mean and its 95 % t interval over the participants (no m-effect test)."""
    from scipy import stats as sstats
    own = np.array([s["arms"][arm][:trials][-2:, 0].mean() for s in sessions])
    half = sstats.t.ppf(0.975, len(own) - 1) * own.std(ddof=1) / np.sqrt(len(own))
    return {"effect": None, "best": float(own.mean()), "lo": float(max(own.mean() - half, -4.0)),
            "hi": float(min(own.mean() + half, 4.0))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pool", type=int, default=500, help="participants per scenario")
    ap.add_argument("--studies", type=int, default=400)
    ap.add_argument("--subjects", default="10,20")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--sessions", type=Path, help="a file keeping the simulated sessions between runs")
    ap.add_argument("--jobs", type=int, default=-1)
    ap.add_argument("--only-sessions", action="store_true", help="simulate the sessions and stop")
    ap.add_argument("--only", help="analyse only the designs whose name holds this text")
    args = ap.parse_args()
    scenarios = args.scenarios.split(",")
    have = pool(scenarios, args.pool, args.sessions, args.jobs)
    if args.only_sessions:
        return
    print(f"`python benchmarks/stat_adaptive_analysis.py --pool {args.pool} --studies {args.studies} --subjects "
          f"{args.subjects}`\n")
    print("| scenario (truth) | design, analysis | subjects | trials each | m effect found | set covers the truth "
          "(95 % CP) | median set width | median error | set inside the range | trials to the paper's width: "
          "median, 90th pct |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for scenario in scenarios:
        sessions = have[scenario][:args.pool]
        mean_curve = np.mean([s["curve"] for s in sessions], axis=0)
        truth = None if scenario == "flat" else float(GRID[::10][int(np.argmin(mean_curve))])
        for n in (int(x) for x in args.subjects.split(",")):
            rng = np.random.default_rng([n, list(SCENARIOS).index(scenario)])
            picks = [rng.choice(len(sessions), n, replace=False) for _ in range(args.studies)]
            done = {}
            for arm, method, trials in (c for c in CELLS if not args.only or args.only in c[0]):
                items = [([sessions[i] for i in pick], arm, method, trials, k) for k, pick in enumerate(picks)]
                done[arm, method, trials] = map_jobs(study, items, n_jobs=args.jobs)
                last = trials == max(t for a, m, t in CELLS if (a, m) == (arm, method))
                print(_row(scenario, truth, (f"{arm}, {method}", n, trials), done[arm, method, trials])
                      + f" {_reach(done, arm, method) if last else ''} |", flush=True)


def _reach(done: dict, arm: str, method: str) -> str:
    """Per study, the fewest trials a session (of those run) from which the design's set is as
    narrow as the paper design's at 144 on the same participants (by level means, as analyze fits
    it): median and 90th percentile over the studies ("144+": not by 144)."""
    paper = done.get(("paper 9 x 16", "level means", 144))
    runs = sorted(t for a, m, t in done if (a, m) == (arm, method))
    if paper is None or not runs:
        return ""
    width = {t: [o["hi"] - o["lo"] for o in done[arm, method, t]] for t in runs}
    reach = [next((t for k, t in enumerate(runs) if all(width[u][i] <= p["hi"] - p["lo"] + 1e-9 for u in runs[k:])),
                  10 ** 6) for i, p in enumerate(paper)]
    say = lambda x: f"{runs[-1]}+" if x > runs[-1] else f"{x:.0f}"  # noqa: E731
    return f"{say(np.median(reach))}, {say(np.percentile(reach, 90))}"


def _row(scenario: str, truth: float | None, cell: tuple[str, int, int], out: list[dict]) -> str:
    """A table row: cell (design and analysis, subjects a study, main trials a session)."""
    arm, n, trials = cell
    done = [o for o in out if o["lo"] is not None]
    found = None if out[0]["effect"] is None else np.mean([o["effect"] for o in out])
    width = np.median([o["hi"] - o["lo"] for o in done])
    inside = np.mean([o["lo"] > -4 + 1e-9 and o["hi"] < 4 - 1e-9 for o in done])
    cells = [f"{scenario} ({'none' if truth is None else f'm = {truth:+.2f}'})", arm, str(n), str(trials),
             "(no test)" if found is None else f"{100 * found:.1f} %"]
    if truth is None:
        cells += ["(no lowest point)", f"{width:.2f}", "", f"{100 * inside:.1f} %"]
    else:
        hit = sum(o["lo"] <= truth <= o["hi"] for o in done)
        lo, hi = _clopper_pearson(hit, len(done))
        err = np.median([o["best"] - truth for o in done])
        cells += [f"{100 * hit / len(done):.1f} % ({100 * lo:.1f}-{100 * hi:.1f})", f"{width:.2f}", f"{err:+.2f}",
                  f"{100 * inside:.1f} %"]
    return "| " + " | ".join(cells) + " |"


if __name__ == "__main__":
    main()
