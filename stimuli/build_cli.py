"""`build_stimuli`: a protocol and sample walks in, a verified stimulus set out.

    build_stimuli --protocol protocols/paper.toml [--motions DIR | --dataset demo|bandai-namco]
                  [--targets NAME ...] [--out DIR] [--no-fix-feet] [--no-fix-arms] [--force]
                  [--jobs N] [--no-cache]
    build_stimuli preview --stimuli DIR --walker NAME [--m M | --original] [--out FILE.gif]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from core.commands import CommandError, report, run
from core.jobs import jobs_for

# the synthesis is loaded when a set must be computed: --help, a set up to date and one kept in the
# cache start in a fraction of a second
from .build import build_set, default_set_path
from .protocol import load_protocol
from .sample import walks_from_dataset, walks_from_folder
from .store import load


def _build(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="build_stimuli", description="Build a precomputed stimulus set.",
                                 epilog="see one stimulus: build_stimuli preview --stimuli DIR --walker NAME "
                                 "[--m M | --original] (an animated GIF; build_stimuli preview --help)")
    ap.add_argument("--protocol", default="protocols/paper.toml")
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--motions", help="folder of BVH sample walks")
    src.add_argument("--dataset", choices=["demo", "bandai-namco"], help="named sample walks (default: the protocol's)")
    ap.add_argument("--targets", nargs="+", help="target walker names (default: the protocol's choice)")
    ap.add_argument("--out", help="output folder (default stimulus-sets/<study>-<data>)")
    ap.add_argument("--fix-feet", action=argparse.BooleanOptionalAction, default=None,
                    help="pin stance feet to the belt and onto the floor with leg IK (default: the protocol's, on)")
    ap.add_argument("--fix-arms", action=argparse.BooleanOptionalAction, default=None,
                    help="keep hands out of the torso with arm IK (default: the protocol's, on)")
    ap.add_argument("--unit", action="append", metavar="UNIT | PATTERN=UNIT",
                    help="the takes' length unit (mm, cm, m, in, cmu; default: the protocol's, found from the "
                    "walker's height), or for the takes whose names match PATTERN alone ('child_*=in'; repeat it)")
    ap.add_argument("--force", action="store_true", help="replace a set built from other inputs")
    ap.add_argument("--jobs", type=int, metavar="N",
                    help="workers to build on, -1 every core (default: every core for 60 takes or more, else one); "
                    "the set is the same whatever N is")
    ap.add_argument("--no-cache", action="store_true",
                    help="build from nothing: read no take, space or set kept in the user cache folder, keep none")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    try:
        protocol = load_protocol(args.protocol)
        if args.unit:
            from synthesis.units import parse_units
            protocol = protocol.model_copy(update={"stimuli": protocol.stimuli.model_copy(
                update={"unit": parse_units(args.unit)})})
        walks = walks_from_folder(args.motions) if args.motions else \
            walks_from_dataset(args.dataset or protocol.stimuli.dataset, protocol)
        out = Path(args.out) if args.out else default_set_path(protocol, walks.label)
        stim, status = build_set(protocol, walks, out, targets=args.targets, fix_feet=args.fix_feet,
                                 fix_arms=args.fix_arms, force=args.force, progress=not args.quiet,
                                 n_jobs=jobs_for(len(walks.inputs), args.jobs), cache=not args.no_cache)
    except (CommandError, ValueError, OSError) as err:
        return report(err, where=args.out, kept="an existing set there is unchanged (a set is written to a "
                                               "temporary folder and renamed into place)")
    n = len(stim.manifest["stimuli"])
    print(f"{status}: {stim.path} ({n} stimuli, {len(stim.walkers)} walkers, targets {', '.join(stim.targets)}) "
          f"in {time.perf_counter() - start:.1f} s")
    print(f"takes: {stim.manifest['capture']}")
    print(f"verdict: {stim.manifest['verdict']['line']}")
    print(summary_line(stim.manifest["fidelity"]))
    print(f"report: {stim.path / 'quality.md'} (per stimulus: quality.csv, fidelity.csv)")
    return 0


def _fmt(v, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def summary_line(s: dict) -> str:
    """One line for build_stimuli's output, from the manifest's fidelity summary."""
    return (f"fidelity: re-projected scale off by {_fmt(s['scale_error_median'], '.1%')} median "
            f"(worst {_fmt(s['scale_error_max'], '.1%')}), cosine {_fmt(s['cosine_median'], '.3f')} median "
            f"(worst {_fmt(s['cosine_min'], '.3f')}), mean walk at {_fmt(s['mean_walk_scale_max'], '.1%')} of the "
            f"walker; past the walker {_fmt(s['survival_scores_median'], '.0%')} of the intended exaggeration kept "
            f"(median, scores; limits bound {s['limits_bind']} of {s['stimuli_past_the_walker']}); m = 0 vs the "
            f"recorded loop ({s['m0_walkers']} walkers): duration off by at most "
            f"{_fmt(s['m0_duration_error_max'], '.2%')}, joint distance "
            f"{_fmt(s['m0_joint_distance_cm_median'], '.2f')} cm "
            f"median (worst {_fmt(s['m0_joint_distance_cm_max'], '.2f')}), knee and elbow angles within "
            f"{_fmt(s['m0_angle_p95_deg_max'], '.2f')} deg at the 95th percentile, skating "
            f"{_fmt(s['m0_skate_excess_cm_median'], '+.2f')} cm median")


def _preview(argv: list[str]) -> int:
    from .plots import preview
    ap = argparse.ArgumentParser(prog="build_stimuli preview", description="Animated GIF of one stimulus.")
    ap.add_argument("--stimuli", required=True)
    ap.add_argument("--walker", required=True)
    level = ap.add_mutually_exclusive_group()
    level.add_argument("--m", type=float, default=0.0)
    level.add_argument("--original", action="store_true")
    ap.add_argument("--azimuth", type=float, default=45.0, help="view angle about the vertical, degrees")
    ap.add_argument("--out", help="GIF path (default <set>/previews/<walker>_<m>.gif)")
    args = ap.parse_args(argv)
    try:
        stim = load(args.stimuli)
        m = None if args.original else args.m
        stim.entry(args.walker, m)
    except (CommandError, KeyError) as err:
        print(f"error: {err.args[0] if isinstance(err, KeyError) else err}", file=sys.stderr)
        return 2
    name = f"{args.walker}_{'original' if m is None else f'm{m:+g}'}.gif"
    out = Path(args.out) if args.out else Path(args.stimuli) / "previews" / name
    out.parent.mkdir(parents=True, exist_ok=True)
    print(f"wrote {preview(stim, args.walker, m, out, azimuth_deg=args.azimuth)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    body = (lambda a: _preview(a[1:])) if argv and argv[0] == "preview" else _build
    return run(body, argv, "no set was changed (a set is written whole, then put in place)")


if __name__ == "__main__":
    sys.exit(main())
