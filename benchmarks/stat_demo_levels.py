"""How often the demo's one session loses a level (issue 44): the model observer's session of the
demo protocol, 50 seeds, for 1-3 repetitions of the design, each analysed alone as "The two
commands" analyse it; a level is lost when the fit leaves it out (fewer than 3 correct trials).

Run: python benchmarks/stat_demo_levels.py [--seeds 50] [--repetitions 1 2 3]
Prints, per design, the share of sessions that lose at least one level, the levels lost per session
and the trials a session has (its length at the protocol's timing). A session keeps an answer
(a quartic with residual degrees of freedom) while it keeps 6 levels or more.
"""
from __future__ import annotations

import argparse
import re
import tempfile
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--repetitions", type=int, nargs="+", default=[1, 2, 3])
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from common import emit, table

    from analysis import analyze
    from experiment.design import planned_length
    from simulation.simulate_cli import main as simulate
    from stimuli import build_set, load_protocol, walks_from_dataset
    base = Path(tempfile.mkdtemp())
    demo = load_protocol(ROOT / "protocols" / "demo.toml")
    stim, _ = build_set(demo, walks_from_dataset("demo", demo), base / "set", progress=False)
    rows = []
    for reps in args.repetitions:
        proto = base / f"demo-{reps}.toml"
        proto.write_text(re.sub(r"(?m)^repetitions = \d+", f"repetitions = {reps}",
                                (ROOT / "protocols" / "demo.toml").read_text()))
        lost = []
        for seed in range(args.seeds):
            out = base / f"r{reps}-s{seed}"
            assert simulate(["--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "1",
                             "--seed", str(seed), "--out", str(out)]) == 0
            r = analyze(out, n_boot=50).as_dict()
            lost.append(len(r["levels"]["dropped"]) + len(r["levels"]["missing"]))
        p = load_protocol(proto)
        trials = len(stim.targets) * len(p.stimuli.levels) * reps + p.design.practice_trials
        share = sum(n > 0 for n in lost) / len(lost)
        rows.append([reps, trials, f"{60 * planned_length(p, trials):.1f}",
                     f"{share:.0%} ({sum(n > 0 for n in lost)} of {len(lost)})",
                     f"{sum(lost) / len(lost):.2f} ({max(lost)})"])
    emit("demo_levels",
        f"`python benchmarks/stat_demo_levels.py --seeds {args.seeds}`: the demo protocol's one session "
         "answered by the template model observer (`simulate`, as `run_session --autopilot` answers it), "
         f"{args.seeds} seeds per design, each analysed alone. A level is lost when the fit leaves it out (fewer "
         "than 3 correct trials); a session keeps an answer (a quartic with residual degrees of freedom) while it "
         "keeps 6 levels or more.\n\n"
         + table(["repetitions", "trials", "minutes", "sessions losing a level", "levels lost per session: mean (max)"],
                 rows))


if __name__ == "__main__":
    main()
