"""`exaggerate`: fit the gait space on sample walks and write exaggerated walks as BVH."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from core.atomic import write_json
from core.commands import CommandError, run
from core.jobs import jobs_for

from . import __version__
from .units import UNITS, UP_AXES, parse_units

# the synthesis is loaded once the arguments are read: --help starts at once
if TYPE_CHECKING:
    from .motion import Motion
    from .space import GaitSpace


def load_walks(dataset: str | None, motions: str | None) -> "tuple[list[Motion], list[Motion]]":
    """(sample walks, the folder's) from a folder of BVH files, a named data set ('demo',
    'bandai-namco'), or both (a lab's takes pooled with a data set); neither: 'demo'."""
    from .bvh import read_bvh_folder
    own = read_bvh_folder(motions) if motions else []
    if motions and dataset is None:
        return own, own
    if (dataset or "demo") == "demo":
        from .demo import demo_walkers
        sample = demo_walkers()
    else:
        from .datasets import fetch
        sample = read_bvh_folder(fetch(dataset))
    clash = sorted({m.name for m in own} & {m.name for m in sample})
    if clash:
        raise CommandError(f"{motions}: {', '.join(clash[:5])} {'is' if len(clash) == 1 else 'are'} also the name of a "
                           f"take in {dataset}; rename the lab's file")
    return own + sample, own


# the levels a walk can be asked at: the mean walk up to four times the walker's deviation (as protocols)
M_RANGE = (-4.0, 12.0)


def main(argv: list[str] | None = None) -> int:
    return run(_main, argv, "every BVH file written is complete (each is renamed into place only when whole)")


# a floor that rises more than this over the take is named when levelled (the 205 straight real takes
# here: at most 0.11 cm per m; a walkway 1 m in 100 rises 1 cm per m)
TILT_SAID_CM_PER_M = 0.5


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="exaggerate", description=__doc__)
    ap.add_argument("--dataset", choices=["demo", "bandai-namco"],
                    help="sample walks: the built-in synthetic population (the default without --motions) or the "
                         "real data set; with --motions, pooled with the folder's takes")
    ap.add_argument("--motions", help="folder of BVH sample walks, any skeleton (docs/motion-capture.md); "
                                      "with --dataset, a lab's takes (one is enough) against that sample")
    ap.add_argument("--walkers", nargs="*", help="names of the walks to exaggerate (default: all; with --dataset "
                                                 "and --motions, the folder's)")
    ap.add_argument("--m", nargs="*", type=float, default=[float(m) for m in range(-4, 5)],
                    help="exaggeration levels, -4 to 12 (default -4..4; -4 = mean walk, 4 = double deviation)")
    ap.add_argument("--out", default="out/exaggerated", help="output folder (default out/exaggerated)")
    ap.add_argument("--pose", default="tangent", choices=["tangent", "euler"])
    ap.add_argument("--timing", default="registration", choices=["registration", "stride"],
                    help="registration (default): each walker's own timing, exaggerated with its pose; "
                         "stride: the paper's T = k l + a from the stride length")
    ap.add_argument("--feet", nargs=2, metavar=("LEFT", "RIGHT"),
                    help="the left and right foot (ankle) joints, where their names do not say so")
    ap.add_argument("--joint-map", metavar="FILE",
                    help="TOML file naming the takes' joints for the figure's roles where names do not say: "
                         "[joints] Hips = \"pelvis\" ...")
    ap.add_argument("--unit", action="append", metavar="UNIT | PATTERN=UNIT",
                    help=f"the takes' length unit ({', '.join(UNITS)}; default: found from the walker's height), or "
                    "for the takes whose names match PATTERN alone ('child_*=in'; repeat it)")
    ap.add_argument("--up", default="auto", choices=["auto", *UP_AXES],
                    help="the takes' up axis (default: found from feet to head)")
    ap.add_argument("--components", type=float, help="components kept: a count, or a variance fraction < 1")
    ap.add_argument("--jobs", type=int, metavar="N",
                    help="workers the takes are prepared on, -1 every core (default: every core for 60 takes or "
                    "more, else one); the space is the same whatever N is")
    ap.add_argument("--no-cache", action="store_true",
                    help="fit from nothing: read no take or space kept in the user cache folder, keep none")
    return ap


def _main(argv: list[str] | None) -> int:
    args = _parser().parse_args(argv)
    bad = [m for m in args.m if not (np.isfinite(m) and M_RANGE[0] <= m <= M_RANGE[1])]
    if bad:
        print(f"error: --m must be numbers from {M_RANGE[0]:g} to {M_RANGE[1]:g} (the mean walk to four times the "
              f"walker's deviation), got {', '.join(f'{m:g}' for m in bad)}", file=sys.stderr)
        return 2
    from .joint_map import read_joint_map
    from .space import GaitSpace
    try:
        joint_map = read_joint_map(args.joint_map) if args.joint_map else None
        unit = parse_units(args.unit) if args.unit else "auto"
        walks, own = load_walks(args.dataset, args.motions)
        lab = {m.name for m in own} if args.motions and args.dataset else None
        n_comp = None if args.components is None else (int(args.components) if args.components >= 1
                                                       else args.components)
        space = GaitSpace(n_components=n_comp, pose=args.pose, timing=args.timing, on_error="skip",
                          feet=tuple(args.feet) if args.feet else None, joint_map=joint_map, unit=unit,
                          up=args.up, n_jobs=jobs_for(len(walks), args.jobs),
                          cache=not args.no_cache).fit(walks)
    except (CommandError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    prepared = dict(zip(space.names_, space.walks_))
    names = args.walkers or ([n for n in space.names_ if n in lab] if lab is not None else space.names_)
    skipped = dict(space.skipped_)
    for n in names:
        if n not in prepared:
            print(f"error: {skipped[n]}" if n in skipped else f"error: no walk named {n}", file=sys.stderr)
            return 2
    out = Path(args.out)
    if _write(space, prepared, names, args.m, out=out) != 0:
        return 2
    _said(space, len(names) * len(args.m), out)
    return 0


def _write(space: "GaitSpace", prepared: dict, names: list[str], levels: list[float], *, out: Path) -> int:
    """Each walk at each level as BVH on its own stance feet, then space.json; 2 where the disk refused."""
    summary = {
        "version": __version__, "walks": space.names_, "skipped": space.skipped_,
        "reference": space.names_[space.reference_], "components": len(space.components_),
        "explained_variance_ratio": np.round(space.explained_variance_ratio_, 6).tolist(),
        "captures": {n: c.as_dict() for n, c in space.captures_.items()},
        "floor_rise_cm_per_m": {w.name: round(w.floor_rise, 3) for w in space.walks_},
        "stride_fit": {"slope_s_per_cm": space.stride_fit_.slope, "intercept_s": space.stride_fit_.intercept,
                       "r2": space.stride_fit_.r2},
    }
    from .bvh import write_bvh
    from .contacts import on_stance_feet
    try:
        out.mkdir(parents=True, exist_ok=True)
        sk = space.skeleton_
        feet = [(sk.index(f"Foot_{s}"), sk.index(f"Toes_{s}")) for s in "LR"]
        for name in names:
            for m in levels:
                syn = space.synthesise(prepared[name], m)
                walk, _ = on_stance_feet(syn.motion, syn.contact_at(np.arange(syn.motion.n_frames) / syn.motion.fps),
                                         feet)
                write_bvh(walk, out / f"{name}_m{m:+g}.bvh")
        write_json(out / "space.json", summary, indent=2)
    except OSError as err:
        print(f"error: cannot write to {out}: {err.strerror or err} ({err.filename or out}); the files written "
              "before it are complete (each is renamed into place only when whole)", file=sys.stderr)
        return 2
    return 0


def _said(space: "GaitSpace", written: int, out: Path) -> None:
    print(f"fitted {len(space.names_)} walks ({len(space.skipped_)} skipped), reference "
          f"{space.names_[space.reference_]}, "
          f"PC1-3 explain {np.round(100 * space.explained_variance_ratio_[:3], 1).tolist()} %, "
          f"stride fit T = {space.stride_fit_.slope:.4f} l + {space.stride_fit_.intercept:.3f} "
          f"(r2 {space.stride_fit_.r2:.2f})")
    from .figure import capture_line
    print(f"takes: {capture_line(space.captures_.values())}")
    tilted = [w for w in space.walks_ if abs(w.floor_rise) >= TILT_SAID_CM_PER_M]
    if tilted:
        print("floors levelled: " + ", ".join(f"{w.name} {'rose' if w.floor_rise > 0 else 'fell'} "
                                              f"{abs(w.floor_rise):.1f} "
                                              "cm per m" for w in tilted))
    print(f"wrote {written} BVH files to {out}/ (on the figure: cm, Y up; space.json says what was "
          "found in each take)")


if __name__ == "__main__":
    sys.exit(main())
