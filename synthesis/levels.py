"""The paper's exaggeration level m and the share of a walker's deviation from the mean walk it
asks for: x = theta0 + (1 + m/4) alpha E, so m = -4 is the mean walk, 0 the walker, 4 twice its
deviation."""
from __future__ import annotations


def level_scale(m: float) -> float:
    """The share 1 + m/4 of the walker's deviation that level `m` asks for."""
    return 1.0 + m / 4.0


def level_of_scale(scale: float) -> float:
    """The level m whose share is `scale`: 4 (scale - 1)."""
    return 4.0 * (scale - 1.0)
