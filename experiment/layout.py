"""Where things go on the screen, in pixels, from sizes in degrees of visual angle."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .look import LOOK


def pixels_per_degree(viewing_distance_cm: float, screen_width_cm: float, screen_width_px: int) -> float:
    """Pixels per degree of visual angle at the screen centre: one degree spans
    2 d tan(0.5 deg) cm at viewing distance d."""
    cm_per_degree = 2 * viewing_distance_cm * math.tan(math.radians(0.5))
    return cm_per_degree * screen_width_px / screen_width_cm


@dataclass(frozen=True)
class Layout:
    """Pixel geometry of a window (origin top left, y down).

    centres: (n, 2) figure centres of the search display; cell: (width, height) of each position's
    box; middle: the window centre (the target alone and the fixation cross); ppd: pixels per
    degree; figure_px: height of a standing figure; scale: factor applied so that the layout fits
    the window (1.0 when it fits as specified).
    """

    size: tuple[int, int]
    centres: np.ndarray
    cell: tuple[float, float]
    middle: tuple[float, float]
    ppd: float
    figure_px: float
    scale: float

    def hit(self, x: float, y: float) -> int | None:
        """The display position whose box (its outline's outer edge, edges included) contains
        (x, y), or None: the space between two boxes belongs to neither (experiment/task.py)."""
        inset = LOOK["box_line_px"] / 2
        dx = np.abs(self.centres[:, 0] - x) <= self.cell[0] / 2 - inset
        dy = np.abs(self.centres[:, 1] - y) <= self.cell[1] / 2 - inset
        inside = np.flatnonzero(dx & dy)
        return int(inside[0]) if inside.size else None


def positions_deg(display, figures: int) -> dict:
    """The search display in degrees of visual angle from the window's middle (x right, y down):
    {"centres": (n, 2) list, "cell": [w, h], "extent": [w, h]}. Both runners scale this one geometry
    by their pixels per degree (experiment/task.py exports it)."""
    cell = [display.cell_width_deg, display.cell_height_deg]
    if display.layout == "grid":
        cols = display.columns
        rows = figures // cols
        col = np.arange(figures) % cols
        row = np.arange(figures) // cols
        centres = np.column_stack([(col - (cols - 1) / 2) * cell[0], (row - (rows - 1) / 2) * cell[1]])
        extent = [cols * cell[0], rows * cell[1]]
    else:
        angle = np.pi / 2 + 2 * np.pi * np.arange(figures) / figures
        r = display.eccentricity_deg
        centres = np.column_stack([r * np.cos(angle), -r * np.sin(angle)])
        extent = [2 * r + cell[0], 2 * r + cell[1]]
    return {"centres": centres.tolist(), "cell": cell, "extent": extent}


def make_layout(display, monitor, figures: int, size: tuple[int, int], *, screen_width_px: int) -> Layout:
    """The layout of `figures` positions for protocol sections `display` and `monitor` in a
    window of `size` pixels on a screen `screen_width_px` wide."""
    ppd = pixels_per_degree(monitor.viewing_distance_cm, monitor.screen_width_cm, screen_width_px)
    w, h = size
    middle = (w / 2, h / 2)
    geo = positions_deg(display, figures)
    extent = np.array(geo["extent"]) * ppd
    scale = min(1.0, LOOK["fit"] * w / extent[0], LOOK["fit"] * h / extent[1])
    centres = np.array(geo["centres"]) * ppd * scale + middle
    cell = np.array(geo["cell"]) * ppd * scale
    return Layout((w, h), centres, (float(cell[0]), float(cell[1])), middle, ppd,
                  display.figure_height_deg * ppd * scale, scale)
