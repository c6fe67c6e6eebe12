"""Forward kinematics over frames and joints, and the quaternion products a walk's limits and pose
vectors are made of, compiled (numba, as the DTW is): a numpy loop over joints made one small matrix
product per joint and per call, and a fit computes the positions of every take a dozen times; a
quaternion product in numpy is sixteen array operations and a stack, and a build's limits search
makes tens of thousands of them on a few thousand rotations each.

The products are numpy generalised ufuncs (they broadcast as numpy does) computing each component
with the same operations in the same order as the numpy formulas they replace, with no fused
multiply-add: the same bits (tests/synthesis/test_pose.py). They are made on first use (loading
them from numba's cache takes 0.3 s: a command that never turns a joint, a rebuild from the cache,
never pays it), one process at a time (:mod:`core.compiled`)."""
from __future__ import annotations

import functools

import numpy as np
from numba import njit

from core.compiled import gufunc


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


_SIGNATURES = ["void(f8[:], f8[:], f8[:])"]


@functools.cache
def products() -> tuple:
    """(quaternion_product, cross_product, quaternion_rotation) as gufuncs: (a, b) -> a b for
    quaternions (..., 4); (a, b) -> a x b for vectors (..., 3); (q, v) -> v turned by q."""
    make = lambda kernel, layout: gufunc(kernel, _SIGNATURES, layout)
    return (make(quaternion_product, "(n),(n)->(n)"), make(cross_product, "(n),(n)->(n)"),
            make(quaternion_rotation, "(k),(n)->(n)"))


def quaternion_product(a, b, out):
    """Unit quaternions (4,) a b, scalar last; the caller checks the last axis is 4."""
    out[0], out[1], out[2], out[3] = product_of(a, b)


def cross_product(a, b, out):
    """a x b of vectors (3,); the caller checks the last axis is 3."""
    out[0], out[1], out[2] = cross_of(a, b)


def quaternion_rotation(q, v, out):
    """Vector v (3,) turned by unit quaternion q (4,), scalar last."""
    out[0], out[1], out[2] = turned_by(q, v)


# the scalar formulas, once: the gufuncs above and the compiled loops of synthesis.limit_speeds and
# synthesis.figure_frames compute with these (a sequence of 4 or 3 numbers in, a tuple out)
@njit(cache=True, nogil=True)
def product_of(a, b):
    """The quaternion product a b, scalar last."""
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


@njit(cache=True, nogil=True)
def cross_of(a, b):
    """The cross product a x b."""
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


@njit(cache=True, nogil=True)
def turned_by(q, v):
    """v turned by the unit quaternion q (scalar last): v + 2 w (u x v) + 2 u x (u x v)."""
    u = (q[0], q[1], q[2])
    a = cross_of(u, v)
    b = cross_of(u, a)
    w = q[3]
    return v[0] + 2.0 * (w * a[0] + b[0]), v[1] + 2.0 * (w * a[1] + b[1]), v[2] + 2.0 * (w * a[2] + b[2])
