"""How a gait space's fit is spread over cores and kept: its per-take steps as jobs
(:func:`core.jobs.map_jobs`) and the keys of what the cache keeps (:mod:`core.cache`).

Each step a take goes through alone (put on the figure, prepared) is a pure function of
the take and what the fit learnt before it, so it runs in any worker and gives the same walk
(registration is not sent out: a walk's DTW takes 2 ms, less than sending it). A
take on the figure is kept by the take's content, the settings that put it there and the code; a
fitted space by its takes' keys, all its parameters and the code.
"""
from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from core.cache import Cache, code_digest, key_of
from core.jobs import map_jobs, warm_up

from .gait_events import GaitCycleError
from .pose import Pose
from .preparation import FigureError, PreparedWalk, TakePreparation

# parameters that say how a space is fitted, not what it is: never in a key, never compared
HOW = ("n_jobs", "cache")
# a take on the figure depends on these alone (and the take and the code)
FIGURE_SETTINGS = ("joint_map", "feet", "unit", "up")


def pose_key(pose: Pose) -> bytes:
    """The take's content: its skeleton, rotations, translations, rate and name (a take's name picks
    its unit in a pooled sample, and names it in every message)."""
    sk = pose.skeleton
    return bytes.fromhex(key_of(list(sk.names), [list(c) for c in sk.channels], sk.parents.tobytes(),
                                sk.offsets.tobytes(), sk.end_sites.tobytes(), sk.end_offsets.tobytes(),
                                np.ascontiguousarray(pose.rotations).tobytes(),
                                np.ascontiguousarray(pose.translations).tobytes(), float(pose.fps), pose.name))


def figure_key(space, pose: bytes) -> str:
    """The key of one take on the figure."""
    settings = {k: getattr(space, k) for k in FIGURE_SETTINGS}
    return key_of("figure", code_digest("core", "synthesis"), settings, pose)


def space_key(space, poses: list[bytes]) -> str | None:
    """The key of a fitted space, or None for one that is not kept (a canonical skeleton given)."""
    if space.skeleton is not None:
        return None
    params = {k: v for k, v in space.get_params().items() if k not in HOW}
    return key_of("space", code_digest("core", "synthesis"), params, b"".join(poses))


def on_figure(pose: Pose, space) -> tuple[Pose, object] | FigureError:
    """(the take on the figure, its Capture), or the error that says why it cannot be put there."""
    try:
        return space.capture(pose)
    except FigureError as err:
        return err


def prepared(figure: Pose, preparation: TakePreparation) -> PreparedWalk | GaitCycleError:
    """The take prepared (steps 3-6), or the error that says why it cannot be."""
    try:
        return preparation.prepare(figure)
    except GaitCycleError as err:
        return err


def usable(space, takes: list, made: list) -> list[tuple]:
    """[(take, result)] of the results that are not errors; an error is raised (on_error='raise') or its
    take skipped with the reason (``space.skipped_``)."""
    out = []
    for take, result in zip(takes, made):
        if not isinstance(result, Exception):
            out.append((take, result))
        elif space.on_error == "raise":
            raise result
        else:
            space.skipped_.append((take.name, str(result)))
    return out


def fit_or_read(space, motions: Sequence) -> None:
    """Set the space's learned attributes: fitted on `motions`, or read from the cache where the
    same takes were fitted with the same parameters and code (``space.cache``)."""
    poses = [m if isinstance(m, Pose) else Pose.from_motion(m) for m in motions]
    keys = [pose_key(p) for p in poses]
    kept = Cache("spaces", enabled=space.cache)
    key = space_key(space, keys)
    learnt = kept.get(key) if key else None
    if learnt is None:
        warm_up(space.n_jobs, "synthesis.space")  # the workers start while the first takes are looked up
        work = type(space)(**space.get_params())
        work._fit(poses, keys)
        learnt = {k: v for k, v in vars(work).items() if k.endswith("_")}
        if key:
            kept.put(key, learnt)
    for k, v in learnt.items():
        setattr(space, k, v)


def warn_skipped(space) -> None:
    for _, reason in space.skipped_:  # one line each, naming the take (a command prints them as they are)
        warnings.warn(f"skipped {reason}", stacklevel=3)
    once = [w.name for w in space.walks_ if w.once]
    if once:
        warnings.warn(f"{len(once)} short passes with one whole gait cycle, each used as that cycle played twice: "
                      + ", ".join(once), stacklevel=3)


def figures(space, poses: list[Pose], keys: list[bytes]) -> list:
    """Each take on the figure, or the error that says why it cannot be put there (kept in the
    cache by the take's content)."""
    kept = Cache("takes", enabled=space.cache, keep=2000)
    names = [figure_key(space, k) for k in keys] if space.cache else [None] * len(poses)
    found = [kept.get(n) for n in names]
    todo = [i for i, f in enumerate(found) if f is None]
    for i, made in zip(todo, map_jobs(on_figure, [poses[i] for i in todo], space, n_jobs=space.n_jobs)):
        found[i] = made
        kept.put(names[i], made)
    return found
