"""The paper's figures for a stimulus set (Fig. 1, 2, 4) and animated previews of stimuli."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from .store import StimulusSet, project, stimulus_file  # noqa: E402


def _draw(ax, pts2d: np.ndarray, parents: list[int], **style) -> None:
    for child, parent in enumerate(parents):
        if parent >= 0:
            ax.plot(pts2d[[parent, child], 0], pts2d[[parent, child], 1], solid_capstyle="round", **style)


def write_figures(folder: Path, space, targets: list[str], originals: dict, *, arrays: dict[str, np.ndarray],
                  parents: list[int], levels: list[float]) -> None:
    """fig1_pc_plane.png, fig2_stride_duration.png and fig4_exaggeration.png in `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    names = space.names_
    is_target = np.array([n in targets for n in names])
    scores = space.scores_
    pc2 = scores[:, 1] if scores.shape[1] > 1 else np.zeros(len(names))

    fig, ax = plt.subplots(figsize=(6, 5))
    ax.scatter(scores[~is_target, 0], pc2[~is_target], s=14, c="0.6", label="walkers")
    ax.scatter(scores[is_target, 0], pc2[is_target], s=30, c="C3", label="targets")
    for n, x, y in zip(np.array(names)[is_target], scores[is_target, 0], pc2[is_target]):
        ax.annotate(n, (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
    evr = space.explained_variance_ratio_
    ax.set_xlabel(f"PC1 ({100 * evr[0]:.1f} %)")
    ax.set_ylabel(f"PC2 ({100 * evr[1]:.1f} %)" if len(evr) > 1 else "PC2")
    ax.set_title("Fig. 1: sample walkers in the PC1-PC2 plane")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "fig1_pc_plane.png", dpi=120)
    plt.close(fig)

    fit = space.stride_fit_
    strides = np.array([w.stride for w in space.walks_])
    durations = np.array([w.duration for w in space.walks_])
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.scatter(strides, durations, s=14, c="C0")
    xs = np.linspace(strides.min(), strides.max(), 50)
    ax.plot(xs, fit.predict(xs), c="C3", label=f"T = {fit.slope:.4f} l + {fit.intercept:.3f}  (r² = {fit.r2:.2f})")
    ax.set_xlabel("stride length l (cm)")
    ax.set_ylabel("duration of two cycles T (s)")
    ax.set_title("Fig. 2: stride length and duration")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "fig2_stride_duration.png", dpi=120)
    plt.close(fig)

    target = targets[0]
    fig, ax = plt.subplots(figsize=(1.3 * len(levels) + 1, 3.4))
    original = project(originals[target][0][0], 0.0)
    height = np.ptp(original[:, 1])
    for k, m in enumerate(levels):
        pts = arrays[stimulus_file(target, m)][0]
        shift = np.array([k * 0.6 * height, 0.0])
        _draw(ax, original + shift - [original[:, 0].mean(), 0], parents, color="0.75", lw=2.5)
        p2 = project(pts, 0.0)
        _draw(ax, p2 + shift - [p2[:, 0].mean(), 0], parents, color="C3" if m else "k", lw=1.5)
        ax.text(shift[0], -0.08 * height + original[:, 1].min(), f"m = {m:g}", ha="center", fontsize=8)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"Fig. 4: {target} at each level, left heel strike (grey: the original walk)", fontsize=9)
    fig.tight_layout()
    fig.savefig(folder / "fig4_exaggeration.png", dpi=120)
    plt.close(fig)


def preview(stimulus_set: StimulusSet, walker: str, m: float | None, out: Path, *, azimuth_deg: float = 45.0,
            fps: float = 30.0, loops: int = 2) -> Path:
    """An animated GIF of one stimulus (m=None: the walker's original walk), `loops` times round."""
    pts = stimulus_set.positions(walker, m)
    rate = stimulus_set.display_rate
    step = _gif_step(rate, fps)
    frames = np.concatenate([np.arange(0, len(pts), step)] * loops)
    p2 = project(pts, azimuth_deg)
    lo, hi = p2.reshape(-1, 2).min(0), p2.reshape(-1, 2).max(0)
    fig, ax = plt.subplots(figsize=(3, 4))
    parents = stimulus_set.parents

    def draw(k):
        ax.clear()
        ax.axhline(0.0, color="0.6", lw=1)  # the floor the figure stands on (height 0, level in this view)
        _draw(ax, p2[k], parents, color="k", lw=2)
        ax.set_xlim(lo[0] - 10, hi[0] + 10)
        ax.set_ylim(lo[1] - 5, hi[1] + 5)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.set_title(f"{walker} {'original' if m is None else f'm = {m:g}'}", fontsize=8)

    anim = FuncAnimation(fig, draw, frames=frames, interval=1000 / fps)
    out = Path(out)
    anim.save(out, writer=PillowWriter(fps=rate / step))
    plt.close(fig)
    return out


def _gif_step(rate: float, fps: float) -> int:
    """Every how many clip frames a GIF shows one: the fewest that keep it at or under `fps` and
    whose time is a whole number of centiseconds (a GIF's unit, so it plays at the clip's own speed;
    60 Hz: every 3rd, 50 ms), else the nearest to `fps`."""
    least = max(1, int(np.ceil(rate / fps - 1e-9)))
    for step in range(least, least + 12):
        if abs(step * 100.0 / rate - round(step * 100.0 / rate)) < 1e-6:
            return step
    return least
