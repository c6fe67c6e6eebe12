"""Forward kinematics over frames and joints, compiled (numba, as the DTW is): a numpy loop over
joints made one small matrix product per joint and per call, and a fit computes the positions of
every take a dozen times."""
from __future__ import annotations

import numpy as np
from numba import njit


def forward_kinematics(parents: np.ndarray, rotations: np.ndarray, translations: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Global rotation matrices (F, J, 3, 3) and positions (F, J, 3).

    parents: (J,) parent index, -1 for the root, parents before children.
    rotations: (F, J, 3, 3) local rotation matrices; translations: (F, J, 3) local offsets.
    """
    rotations = np.ascontiguousarray(rotations, dtype=np.float64)
    translations = np.ascontiguousarray(translations, dtype=np.float64)
    return _chain(np.asarray(parents, dtype=np.int64), rotations, translations)


@njit(cache=True, nogil=True)
def _chain(parents, rot, trans):
    glob_r, glob_p = np.empty_like(rot), np.empty_like(trans)
    for f in range(rot.shape[0]):
        for j in range(rot.shape[1]):
            p = parents[j]
            for a in range(3):
                if p < 0:
                    glob_p[f, j, a] = trans[f, j, a]
                    for b in range(3):
                        glob_r[f, j, a, b] = rot[f, j, a, b]
                    continue
                at = glob_p[f, p, a]
                for b in range(3):
                    at += glob_r[f, p, a, b] * trans[f, j, b]
                    turn = 0.0
                    for k in range(3):
                        turn += glob_r[f, p, a, k] * rot[f, j, k, b]
                    glob_r[f, j, a, b] = turn
                glob_p[f, j, a] = at
    return glob_r, glob_p


def end_site_positions(glob_r: np.ndarray, glob_p: np.ndarray, parents: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(F, E, 3) End Site positions from their parents' global transforms and (E, 3) offsets."""
    return glob_p[:, parents] + np.einsum("feab,eb->fea", glob_r[:, parents], offsets)
