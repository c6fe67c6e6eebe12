"""Forward kinematics, vectorised over frames."""
from __future__ import annotations

import numpy as np


def forward_kinematics(parents: np.ndarray, rotations: np.ndarray, translations: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Global rotation matrices (F, J, 3, 3) and positions (F, J, 3).

    parents: (J,) parent index, -1 for the root, parents before children.
    rotations: (F, J, 3, 3) local rotation matrices; translations: (F, J, 3) local offsets.
    The only Python loop is over joints; every step is vectorised over frames.
    """
    glob_r = np.empty_like(rotations)
    glob_p = np.empty_like(translations)
    for j, p in enumerate(parents):
        if p < 0:
            glob_r[:, j] = rotations[:, j]
            glob_p[:, j] = translations[:, j]
        else:
            glob_r[:, j] = glob_r[:, p] @ rotations[:, j]
            glob_p[:, j] = glob_p[:, p] + np.einsum("fab,fb->fa", glob_r[:, p], translations[:, j])
    return glob_r, glob_p


def end_site_positions(glob_r: np.ndarray, glob_p: np.ndarray, parents: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(F, E, 3) End Site positions from their parents' global transforms and (E, 3) offsets."""
    return glob_p[:, parents] + np.einsum("feab,eb->fea", glob_r[:, parents], offsets)
