"""`simulate`: model observers answer a stimulus set, writing sessions as run_session does.

    simulate --stimuli DIR --protocol P --subjects 20 --observer template|norm --seed S --out results-sim/
    simulate power --stimuli DIR --protocol P --subjects 5,10,20,40 --reps 200 [--observer ...] --out DIR
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from core.commands import CommandError, report, run
from experiment.record_errors import WriteError
from observers import OBSERVERS, load_params
from stimuli import load, load_protocol

from .sessions import Simulator, write_sessions


def _common(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--stimuli", required=True, help="stimulus set folder")
    ap.add_argument("--protocol", default="protocols/paper.toml")
    ap.add_argument("--observer", choices=OBSERVERS, help="model observer (default template, or the --params file's)")
    ap.add_argument("--params", help="TOML file of observer parameters (see observers/models.py)")
    ap.add_argument("--seed", type=int, default=0)


def _setup(args) -> Simulator:
    protocol = load_protocol(args.protocol)
    params = load_params(args.params, args.observer)
    stim = load(args.stimuli)
    stim.check_protocol(protocol)
    return Simulator.create(stim, protocol, params)


def main(argv: list[str] | None = None) -> int:
    return run(_main, argv, "the sessions written before it are whole, the one in progress is not there")


def _main(argv: list[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    power = bool(argv) and argv[0] == "power"
    ap = argparse.ArgumentParser(prog="simulate power" if power else "simulate", description=__doc__)
    _common(ap)
    if power:
        ap.add_argument("--subjects", default="5,10,20,40", help="numbers of subjects, comma-separated")
        ap.add_argument("--reps", type=int, default=200)
        ap.add_argument("--bootstrap", type=int, default=4000,
                        help="bootstrap resamples per analysis (default 4000, as analyze)")
        ap.add_argument("--jobs", type=int, default=-1, metavar="N",
                        help="workers the simulated studies run on (default -1: every core; the table is the same)")
        ap.add_argument("--truth-subjects", type=int, default=400,
                        help="simulated subjects whose fit is the truth the coverage is judged against (default 400)")
        ap.add_argument("--out", default="power")
    else:
        ap.add_argument("--subjects", type=int, default=20)
        ap.add_argument("--out", default="results-sim")
        ap.add_argument("--force", action="store_true", help="replace existing simulated sessions")
    args = ap.parse_args(argv[1:] if power else argv)
    start = time.perf_counter()
    try:
        if not 0 <= args.seed < 2 ** 63:
            raise ValueError(f"--seed must be a whole number from 0 to 2^63 - 1, got {args.seed}")
        if power:
            try:
                counts = [int(v) for v in args.subjects.split(",")]
            except ValueError:
                raise ValueError(f"--subjects must be whole numbers separated by commas, got "
                                 f"{args.subjects!r}") from None
            if min(counts) < 2:
                raise ValueError("power needs at least 2 subjects per study (subjects are resampled)")
            if args.reps < 1 or args.bootstrap < 10:
                raise ValueError(f"--reps must be at least 1 and --bootstrap at least 10, got {args.reps} and "
                                 f"{args.bootstrap}")
        elif args.subjects < 1:
            raise ValueError(f"--subjects must be at least 1, got {args.subjects}")
        sim = _setup(args)
        if power:
            from .power import power_table, write_power
            table = power_table(sim, counts, args.reps, args.seed, n_boot=args.bootstrap,
                                truth_subjects=args.truth_subjects, n_jobs=args.jobs)
            files = write_power(table, Path(args.out), sim.params.observer)
            print((Path(args.out) / "power.md").read_text())
            print(f"wrote {', '.join(map(str, files))} in {time.perf_counter() - start:.1f} s")
        else:
            files = write_sessions(sim, args.subjects, args.seed, Path(args.out), force=args.force)
            print(f"wrote {len(files)} simulated sessions ({sim.params.observer} observer) to {args.out} "
                  f"in {time.perf_counter() - start:.1f} s")
    except WriteError as err:
        print(f"error: {err}; the sessions before it are complete (rerun with --force once there is space)",
              file=sys.stderr)
        return 2
    except (CommandError, ValueError, OSError) as err:
        return report(err, where=args.out, kept="the sessions finished before it are complete")
    return 0


if __name__ == "__main__":
    sys.exit(main())
