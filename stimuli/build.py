"""Build a stimulus set: find it up to date or kept in the cache, else compute it
(:mod:`stimuli.making`), and write it safely. This module loads no synthesis until a set must be
computed."""
from __future__ import annotations

import contextlib
import fcntl
import json
import shutil
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from core.atomic import new_folder
from core.jobs import one_blas_thread

from .build_errors import BuildError
from .kept_sets import KeptSets, input_key
from .protocol import Protocol, space_settings
from .sample import SampleWalks, walks_from_dataset, walks_from_folder  # noqa: F401 (build's names, as before)
from .store import StimulusSet, foreign_folder, load

if TYPE_CHECKING:
    from synthesis import GaitSpace


def default_set_path(protocol: Protocol, label: str | None = None) -> Path:
    """Where build_stimuli puts a protocol's set when no --out is given."""
    return Path("stimulus-sets") / f"{protocol.study.name}-{label or protocol.stimuli.dataset}"


def build_set(protocol: Protocol, walks: SampleWalks, out: str | Path, targets: list[str] | None = None,
              *, fix_feet: bool | None = None, fix_arms: bool | None = None, force: bool = False,
              progress: bool = True, space: "GaitSpace | None" = None, n_jobs: int | None = None,
              cache: bool = False) -> tuple[StimulusSet, str]:
    """Build (or find up to date) the stimulus set of a protocol; returns (set, 'built' | 'built from
    the cache' | 'up to date').

    The set is written to a temporary folder beside `out` and renamed into place only when
    complete. An existing set built from the same inputs is left alone; one built from other
    inputs is replaced only with force=True. Builds of one `out` run one at a time (a lock file
    beside it), so concurrent builds neither clash nor delete each other's temporary folder.

    space: a GaitSpace already fitted on these walks with the protocol's space settings, so that
    several sets of one sample share one fit (checked: its parameters against the protocol's, its
    walkers against the walks; a BuildError names what differs); None fits one.
    n_jobs: workers the walkers are synthesised and judged on (joblib's: None is 1 unless a
    ``joblib.parallel_config`` says otherwise, -1 every core; docs/fast-builds.md); the set is the
    same byte for byte whatever it is.
    cache: True keeps the takes on the figure, the fitted space and the built set in the user cache
    folder (:mod:`core.cache`) and reads them from there when the same inputs, settings and code
    come again.
    """
    out = Path(out)
    fix = protocol.stimuli.fix_feet if fix_feet is None else fix_feet
    arms = protocol.stimuli.fix_arms if fix_arms is None else fix_arms
    key = input_key(protocol, walks, targets, fix, fix_arms=arms)
    if _manifest_key(out) == key:  # up to date: read it, with no lock (the folder may be read-only)
        return load(out), "up to date"
    if space is not None:
        _check_space(space, protocol, walks)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _build_lock(out):
        return _build_locked(protocol, walks, out, key, targets=targets, fix=fix, arms=arms, force=force,
                             progress=progress, space=space, how=(n_jobs, cache))


def _check_space(space: "GaitSpace", protocol: Protocol, walks: SampleWalks) -> None:
    if not hasattr(space, "names_"):
        raise BuildError("the space given to build the set from is not fitted")
    from synthesis.fitting import HOW
    from synthesis.space import GaitSpace
    params, default = space.get_params(), GaitSpace().get_params()
    # a space that would have stopped at a take it cannot use and did not is one that skipped none;
    # how it was fitted (its workers, its cache) is no part of what it is
    want = {k: v for k, v in {**default, **space_settings(protocol)}.items() if k not in HOW}
    if not space.skipped_:
        want["on_error"] = params["on_error"]
    differ = [f"{k} = {params[k]!r} (the protocol's: {want[k]!r})" for k in want if params[k] != want[k]]
    if differ:
        raise BuildError(f"the space given was fitted with other settings than {protocol.path}'s [stimuli]: "
                         + "; ".join(differ))
    fitted = set(space.names_) | {name for name, _ in space.skipped_}
    names = {m.name for m in walks.motions}
    if fitted != names:
        raise BuildError(f"the space given was fitted on other walks than {walks.label}'s: "
                         f"{len(names - fitted)} of these not in it, {len(fitted - names)} in it not among these")


def _manifest_key(out: Path) -> str | None:
    try:
        return json.loads((out / "manifest.json").read_text()).get("key")
    except (OSError, ValueError, AttributeError):
        return None


@contextlib.contextmanager
def _build_lock(out: Path):
    """One build of `out` at a time: a second waits (and then usually finds the set up to date).
    The lock is released by the system when a build is killed."""
    with open(out.parent / f".{out.name}.lock", "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"waiting for another build of {out} to finish", file=sys.stderr)
            fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _build_locked(protocol, walks, out: Path, key: str, *, targets, fix: bool, arms: bool, force: bool,
                  progress: bool, space: "GaitSpace | None", how: tuple) -> tuple[StimulusSet, str]:
    foreign = foreign_folder(out, "manifest.json", "gait-stimuli/")
    if foreign:  # a results folder, a lab's files: never replaced, --force or not
        raise BuildError(f"{out} is not a stimulus set (it holds {', '.join(foreign)}); nothing is replaced, "
                         "with or without --force: choose another --out")
    if (out / "manifest.json").exists():
        if _manifest_key(out) == key:
            return load(out), "up to date"
        if not force:
            raise BuildError(f"{out} holds a stimulus set built from other inputs or settings; "
                             "pass --force to replace it, or choose another --out")
    for stale in out.parent.glob(f".{out.name}.partial-*"):  # a killed build's (the lock says none is running)
        shutil.rmtree(stale, ignore_errors=True)
    n_jobs, cache = how
    kept = KeptSets(enabled=cache)
    name = kept.name(key, protocol, walks)
    files = kept.get(name)
    with new_folder(out) as tmp:
        if files is not None:
            kept.write(files, tmp)
        else:
            from .making import compute_set, write_set
            with one_blas_thread():
                write_set(tmp, compute_set(protocol, walks, key, targets, fix_feet=fix, fix_arms=arms,
                                           progress=progress, space=space, how=how))
            kept.put(name, tmp)
    return load(out), "built" if files is None else "built from the cache"


