"""Stick figures ready to draw: every stimulus the session needs, projected once at start."""
from __future__ import annotations

import numpy as np

from stimuli import StimulusSet
from stimuli.store import project


class FigureBank:
    """Projected 2-D clips, (frames, points, 2) in pixels relative to the figure's centre.

    View: :func:`stimuli.store.project` from `azimuth_deg`; a standing figure is `figure_px` tall
    (the set's median standing height maps to it), its middle at the figure's centre.
    """

    def __init__(self, stim: StimulusSet, keys: set[tuple[str, float | None]], azimuth_deg: float,
                 figure_px: float, *, bone_px: float, joint_px: float, colour):
        parents = np.array(stim.parents)
        self.bones = np.array([(p, c) for c, p in enumerate(parents) if p >= 0])
        self.rate = stim.display_rate
        floor = stim.manifest["skeleton"]["floor_cm"]
        height = stim.standing_height()
        s = figure_px / height
        self.clips = {}
        for key in keys:
            view = project(stim.positions(*key), azimuth_deg)
            self.clips[key] = np.stack([view[..., 0] * s, -(view[..., 1] - floor - height / 2) * s],
                                       axis=-1).astype(np.float32)
        self.bone_r, self.joint_r = bone_px / 2, joint_px / 2
        self.rgba = tuple(colour) + (1.0,)

    def frame_index(self, key, elapsed: float, phase: float) -> int:
        n = len(self.clips[key])
        return int(np.floor(elapsed * self.rate + phase * n)) % n

    def segments(self, figures: list[tuple[tuple, tuple[float, float], float, float]]) -> np.ndarray:
        """(n, 9) segments for figures given as (key, centre, elapsed seconds, start phase)."""
        pts = np.stack([self.clips[key][self.frame_index(key, t, phase)] + np.asarray(centre, dtype=np.float32)
                        for key, centre, t, phase in figures])  # (figs, P, 2)
        b0, b1 = pts[:, self.bones[:, 0]], pts[:, self.bones[:, 1]]
        bones = np.concatenate([b0, b1], axis=-1).reshape(-1, 4)
        dots = np.repeat(pts.reshape(-1, 2), 2, axis=0).reshape(-1, 4) if self.joint_r > 0 else np.zeros((0, 4))
        out = np.empty((len(bones) + len(dots), 9), dtype=np.float32)
        out[:len(bones), :4] = bones
        out[:len(bones), 4] = self.bone_r
        out[len(bones):, :4] = dots
        out[len(bones):, 4] = self.joint_r
        out[:, 5:] = self.rgba
        return out
