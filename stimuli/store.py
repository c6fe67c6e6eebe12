"""The stimulus-set format on disk, and its loader.

A set is a folder:
- ``manifest.json``: what was built from what (schema below, ``FORMAT``);
- ``walks/<walker>__m<level>.npy`` and ``walks/<walker>__original.npy``: float32 arrays
  (frames, points, 3) of figure point positions in cm, +Y up, facing +Z, walking in place, sampled
  at the manifest's ``display_rate``. Each is a loop: frame ``frames - 1`` is followed by frame 0
  without a jump. ``manifest["skeleton"]`` names the points and their parents (bones);
- ``quality.csv`` / ``quality.md``: the quality figures of every stimulus, before and after the
  clean-up, its measures as a walk against the recorded walkers' range, the verdict, and
  (quality.md) the fidelity section;
- ``fidelity.csv``: per target and level, and per walker at m = 0, how faithful the stimulus is to
  its walker and what it is as a walk (:class:`stimuli.fidelity.Fidelity`);
- ``figures/``: the paper's Fig. 1, 2 and 4 for this set.

Manifest keys: ``format``, ``software`` {name, version}, ``key`` (SHA-256 over everything the
set is built from), ``protocol`` {path, sha256, settings_sha256, settings}, ``inputs``
[{name, sha256, source}], ``display_rate`` (Hz), ``skeleton`` {points, parents, units, up,
facing, root, feet, hands}, ``space`` {walkers, reference, components, explained_variance_ratio,
pose, timing, skipped}, ``stride_fit`` {slope_s_per_cm, intercept_s, r2, n}, ``walkers``
[{name, target, pc1, pc2, duration_s, stride_cm}], ``stimuli`` [{id, walker, kind ('original'
or 'synthesised'), m (null for originals), file, sha256, frames, duration_s, stride_cm,
quality {...} (the clean-up's rules, :mod:`stimuli.quality`), measures {...} (the independent ones,
:class:`stimuli.measures.ClipMeasures`), speed_ratio (its fastest bone against the fastest
recorded), and for synthesised ones limits {binds, joints, duration_factor, timing_share} and beyond
[reasons it lies beyond a person]; for cleaned ones (every level but m = 0) quality_before_fix,
measures_before_fix and cleanup {points_p95_cm, points_max_cm, knee_max_deg, elbow_max_deg}}],
``fix_feet``, ``fix_arms``, ``thresholds`` {torso_radius_cm, contact_tolerance_cm,
below_floor_cm, floor, cleanup_deadband_cm, extension_deg, speed_factor, cycle_factors},
``fidelity`` (the summary of fidelity.csv: medians and worst cases), ``population`` (the recorded
walkers' range, :class:`stimuli.population.Population`), ``verdict`` {synthesised, beyond, line,
stimuli}, ``seal`` (SHA-256 of the rest of the manifest, as ``seal_of`` computes it).

``load`` checks the manifest against ``Manifest`` (the keys the experiment and the observers use,
with their types and ranges), that every stimulus file lies inside the set, the seal (an edited
manifest, e.g. another display_rate, is refused) and every file's SHA-256.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from core.commands import CommandError

FORMAT = "gait-stimuli/2"  # 2: the manifest is sealed


class StimulusSetError(CommandError, ValueError):
    """A stimulus set is missing, incomplete or modified; the message names the file."""


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class SkeletonEntry(_Open):
    points: list[str] = Field(min_length=2)
    parents: list[int]
    floor_cm: float


class WalkerEntry(_Open):
    name: str = Field(pattern=r"^[^/\\]+$")
    target: bool


class StimulusEntry(_Open):
    walker: str
    m: float | None = Field(allow_inf_nan=False)
    file: str = Field(pattern=r"^walks/[^/\\]+\.npy$")  # inside the set's walks/ folder, nowhere else
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    frames: int = Field(gt=0)


class Manifest(_Open):
    """The manifest keys that readers rely on; the others are kept as they are."""

    format: str
    display_rate: float = Field(gt=0, le=1000, allow_inf_nan=False)
    skeleton: SkeletonEntry
    walkers: list[WalkerEntry] = Field(min_length=2)
    stimuli: list[StimulusEntry] = Field(min_length=1)
    seal: str = Field(pattern=r"^[0-9a-f]{64}$")


def foreign_folder(out: Path, marker: str, format_prefix: str) -> list[str]:
    """What makes `out` a folder a command must never replace, with or without --force: the first
    entries of a folder that exists, is not empty, and is not one that command made (its `marker`
    JSON file with a `format` beginning `format_prefix`): a results folder, a lab's own files; and,
    whatever made it, the participants' sessions in it (`sub-*/.../*_beh.tsv`). Empty when `out` may be
    replaced."""
    out = Path(out)
    if not out.is_dir() or not any(out.iterdir()):
        return []
    # a participant's session recorded into it (run_session --results pointed here) is never replaced
    sessions = sorted(str(p.relative_to(out)) for p in out.glob("sub-*/**/*_beh.tsv"))
    if sessions:
        return [f"a participant's session: {s}" for s in sessions[:4]] + (["..."] if len(sessions) > 4 else [])
    try:
        fmt = json.loads((out / marker).read_text()).get("format", "")
    except (OSError, ValueError, AttributeError):
        fmt = ""
    if isinstance(fmt, str) and fmt.startswith(format_prefix):
        return []
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir())
    shown = [n for n in names if not n.startswith(".")] or names
    return shown[:8] + (["..."] if len(shown) > 8 else [])


def seal_of(manifest: dict) -> str:
    """SHA-256 over the manifest's content except its seal (sorted keys, the JSON json.dumps writes)."""
    rest = {k: v for k, v in manifest.items() if k != "seal"}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def project(points: np.ndarray, azimuth_deg: float) -> np.ndarray:
    """(..., 3) figure points (+Y up, the figure facing +Z, its left +X) -> (..., 2) (screen right,
    up) of the orthographic view a camera at `azimuth_deg` degrees about the vertical sees.

    The camera stands at (cos a, 0, sin a) from the figure looking at it, upright: at 0 on the
    figure's left side, so it walks to the screen's left; at 90 in front of it, so its left hand is
    on the screen's right; at 45 (the protocols' default) in front and to its left, so it walks
    towards the screen's left and the viewer, its left side nearer. The one projection the
    previews, the experiment (lab and online) and the model observers use.
    """
    a = np.radians(azimuth_deg)
    # screen right is the camera's forward (-c) crossed with up: (sin a, 0, -cos a)
    return np.stack([points[..., 0] * np.sin(a) - points[..., 2] * np.cos(a), points[..., 1]], axis=-1)


def stimulus_file(walker: str, m: float | None) -> str:
    """Relative file name of a stimulus: the original walk when m is None."""
    return f"walks/{walker}__original.npy" if m is None else f"walks/{walker}__m{m:+g}.npy"


@dataclass(frozen=True)
class StimulusSet:
    """A verified stimulus set. positions(walker, m) gives (frames, points, 3) float32 arrays."""

    path: Path
    manifest: dict

    @property
    def display_rate(self) -> float:
        return float(self.manifest["display_rate"])

    @property
    def walkers(self) -> list[str]:
        return [w["name"] for w in self.manifest["walkers"]]

    @property
    def targets(self) -> list[str]:
        return [w["name"] for w in self.manifest["walkers"] if w["target"]]

    @property
    def levels(self) -> list[float]:
        return sorted({s["m"] for s in self.manifest["stimuli"] if s["m"] is not None})

    @property
    def parents(self) -> list[int]:
        return self.manifest["skeleton"]["parents"]

    def check_protocol(self, protocol) -> None:
        """StimulusSetError unless `protocol` can run on this set: every level it asks for is in the
        set, and its [stimuli] settings (but `levels`, which may be a subset) are the ones the set was
        built from; a run's sidecar would otherwise record settings its stimuli do not have. The
        other sections (timing, display, language) belong to the run, not the set."""
        missing = [m for m in protocol.stimuli.levels if m not in self.levels]
        if missing:
            raise StimulusSetError(f"the stimulus set {self.path} has no stimuli at m = {missing} that the protocol "
                                   "asks for")
        built = (self.manifest.get("protocol", {}).get("settings") or {}).get("stimuli")
        if not isinstance(built, dict):
            return  # a set whose manifest does not say (checked by its seal as it is)
        asked = json.loads(json.dumps(protocol.stimuli.model_dump()))
        differ = sorted(k for k in set(asked) | set(built) if k != "levels" and asked.get(k) != built.get(k))
        if differ:
            said = "; ".join(f"{k} = {json.dumps(asked.get(k))} (the set: {json.dumps(built.get(k))})" for k in differ)
            raise StimulusSetError(f"{protocol.path}: [stimuli] differs from what the stimulus set "
                                   f"{self.path} was built "
                                   f"from: {said}; run with the protocol it was built from, or build a "
                                   f"set for this one")

    def entry(self, walker: str, m: float | None) -> dict:
        for s in self.manifest["stimuli"]:
            if s["walker"] == walker and (s["m"] is None if m is None else s["m"] is not None
                                          and abs(s["m"] - m) < 1e-9):
                return s
        what = "original walk" if m is None else f"m = {m:g}"
        raise KeyError(f"{self.path}: no stimulus for walker {walker!r} at {what}")

    def positions(self, walker: str, m: float | None) -> np.ndarray:
        """(frames, points, 3) cm of a walker's original walk (m=None) or exaggeration level m."""
        return np.load(self.path / self.entry(walker, m)["file"], allow_pickle=False)

    def standing_height(self) -> float:
        """Median over the original walks of the highest point above the floor, cm."""
        floor = self.manifest["skeleton"]["floor_cm"]
        return float(np.median([self.positions(w, None)[..., 1].max() - floor for w in self.walkers]))

    def manifest_sha256(self) -> str:
        return sha256_file(self.path / "manifest.json")


def load(path: str | Path, verify: bool = True) -> StimulusSet:
    """Open a stimulus set, checking every file against the manifest's SHA-256.

    Raises StimulusSetError naming the first missing or modified file.
    """
    path = Path(path)
    manifest_path = path / "manifest.json"
    if not manifest_path.is_file():
        raise StimulusSetError(f"{path}: not a stimulus set (no manifest.json); build one with build_stimuli")
    try:
        manifest = json.loads(manifest_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise StimulusSetError(f"{manifest_path}: not valid JSON: {err}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        got = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise StimulusSetError(f"{manifest_path}: format {got!r}, expected {FORMAT!r}")
    try:
        Manifest.model_validate(manifest)
    except ValidationError as err:
        e = err.errors()[0]
        where = ".".join(str(p) for p in e["loc"])
        raise StimulusSetError(f"{manifest_path}: {where}: {e['msg']} (the set is damaged or was edited; rebuild it "
                               "with build_stimuli --force)") from None
    if manifest["seal"] != seal_of(manifest):
        raise StimulusSetError(f"{manifest_path}: changed since the set was built (its content no longer matches "
                               "its seal); a hand-edited manifest, e.g. another display_rate, would change what "
                               "is shown: rebuild the set with build_stimuli --force")
    names = {w["name"] for w in manifest["walkers"]}
    for s in manifest["stimuli"]:
        if s["walker"] not in names:
            raise StimulusSetError(f"{manifest_path}: stimulus {s['file']} belongs to {s['walker']!r}, not a "
                                   f"walker of the set")
    if verify:
        for s in manifest["stimuli"]:
            f = path / s["file"]
            if not f.is_file():
                raise StimulusSetError(f"{f}: missing from the stimulus set")
            if sha256_file(f) != s["sha256"]:
                raise StimulusSetError(f"{f}: modified since the set was built (SHA-256 differs from the "
                                       "manifest); rebuild the set with build_stimuli --force")
    return StimulusSet(path, manifest)
