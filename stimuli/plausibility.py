"""How far a stimulus's poses lie from every recorded walker's: a judge learnt from the recordings.

The set's other checks are rules (angle ranges, clearances, slides); this one is a measure that
nothing in the synthesis or the clean-up looks at. Each frame of a clip is a feature vector: its
points relative to the body root's floor position (cm; the root's height kept) and their velocities
in the walk-in-place frame times TAU_S (so both are centimetres). Its distance to the nearest frame
of another walker's recorded clip (root mean square over the points) says how far the pose, moving
as it moves, is from anything a person in the sample was seen doing.

The scale comes from the recordings themselves, leave one walker out: every recorded walker's
frames are measured against the other walkers' frames, and the largest of those distances is the
farthest a real walker of this sample lies from the rest. A stimulus with a frame farther than that
from every other walker's recording is beyond what the sample supports, and the verdict names it.

What it catches: poses or movements unlike anyone's in the sample (an arm held where nobody holds
it, a limb moving faster or in another phase than anyone's, a crouch), whatever rule they break or
none. What it cannot: it knows only the sample; a walk unlike this sample but natural for a person
outside it (another style, a child) reads as far, and a fault no farther than a real walker's
oddities (a small skate, a hand grazing the hip) passes. The features are reduced to the principal
components that hold 99.9 % of the recorded frames' variance, so a distance is never more than the
exact one.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

TAU_S = 0.1  # seconds: a velocity of 10 cm/s weighs as 1 cm of pose
EVERY_S = 1.0 / 30.0  # the frames judged and compared, about 30 a second whatever the display rate
_VARIANCE = 0.999
_CHUNK = 4096


def features(points: np.ndarray, root: int, rate: float) -> np.ndarray:
    """(N, 6 P) the features of a looping (F, P, 3) clip at `rate` Hz, N frames about EVERY_S apart.

    Pose: points minus the body root's floor (x, z) position; velocity: the central difference of
    the points round the loop (cm/s), times TAU_S; each divided by sqrt(P), so that the Euclidean
    distance of two features is the root mean square over the points.
    """
    n, p = points.shape[:2]
    pose = points.copy()
    pose[..., [0, 2]] -= points[:, root:root + 1, [0, 2]]
    vel = (np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)) * (rate / 2.0) * TAU_S
    step = max(1, int(round(EVERY_S * rate)))
    frames = np.arange(0, n, step)
    return np.concatenate([pose[frames].reshape(len(frames), -1), vel[frames].reshape(len(frames), -1)],
                          axis=1) / np.sqrt(p)


@dataclass(frozen=True, eq=False)
class Plausibility:
    """The recorded walkers' frames as a reference, and the leave-one-walker-out scale.

    mean_ (D,), components_ (K, D): the features' principal components; reference_ (M, K) the
    recorded frames in them, owner_ (M,) the walker index of each; names_: the walkers; lowo_ (M,)
    each recorded frame's distance to the nearest frame of another walker (cm); limit_cm: the
    largest of lowo_.
    """

    mean_: np.ndarray
    components_: np.ndarray
    reference_: np.ndarray
    owner_: np.ndarray
    names_: tuple[str, ...]
    lowo_: np.ndarray

    @property
    def limit_cm(self) -> float:
        return float(self.lowo_.max())

    @classmethod
    def fit(cls, clips: dict[str, np.ndarray], root: int, rate: float) -> "Plausibility":
        """From the recorded walkers' clips ({name: (F, P, 3)}, at least two)."""
        names = tuple(clips)
        feats = [features(clips[n], root, rate) for n in names]
        owner = np.concatenate([np.full(len(f), k) for k, f in enumerate(feats)])
        data = np.concatenate(feats).astype(np.float64)
        mean = data.mean(axis=0)
        _, sing, vt = np.linalg.svd(data - mean, full_matrices=False)
        share = np.cumsum(sing ** 2) / max(np.sum(sing ** 2), 1e-12)
        k = int(np.searchsorted(share, _VARIANCE) + 1)
        comps = vt[:k]
        ref = ((data - mean) @ comps.T).astype(np.float32)
        out = cls(mean, comps, ref, owner, names, np.zeros(len(ref)))
        # the reference is in walker order, so the walkers' distances line up with it
        lowo = np.concatenate([out._nearest(ref[owner == k], k) for k in range(len(names))])
        return cls(mean, comps, ref, owner, names, lowo)

    @functools.cached_property
    def _reference_sq(self) -> np.ndarray:
        """(M,) each reference frame's squared length, float64 (a frame's own sum: the same whatever frames
        are left out)."""
        return np.sum(self.reference_.astype(np.float64) ** 2, axis=1)

    def _nearest(self, query: np.ndarray, exclude: int) -> np.ndarray:
        """(Q,) distance (cm) of each query (Q, K) to the nearest reference frame not of walker `exclude`."""
        keep = self.owner_ != exclude
        ref, ref_sq = self.reference_[keep], self._reference_sq[keep]
        out = np.empty(len(query))
        for i in range(0, len(query), _CHUNK):
            q = query[i:i + _CHUNK]
            # the nearest found in float32 (a product BLAS makes), its distance computed again exactly
            # (no cancellation); the squared distances are never made as a (Q, M) array
            near = ref[_nearest_index()(np.sum(q.astype(np.float64) ** 2, axis=1), ref_sq, q @ ref.T)]
            out[i:i + _CHUNK] = np.linalg.norm(q.astype(np.float64) - near.astype(np.float64), axis=1)
        return out

    def distances(self, points: np.ndarray, root: int, rate: float, walker: str | None) -> np.ndarray:
        """(N,) each judged frame's distance (cm) to the nearest recorded frame of any walker but
        `walker` (the stimulus's own; None: every walker counts)."""
        q = ((features(points, root, rate) - self.mean_) @ self.components_.T).astype(np.float32)
        own = self.names_.index(walker) if walker in self.names_ else -1
        return self._nearest(q, own)

    def as_dict(self) -> dict:
        return {"walkers": len(self.names_), "frames": int(len(self.reference_)),
                "components": int(len(self.components_)),
                "limit_cm": round(self.limit_cm, 4), "lowo_median_cm": round(float(np.median(self.lowo_)), 4),
                "lowo_p99_cm": round(float(np.percentile(self.lowo_, 99)), 4), "tau_s": TAU_S,
                "every_s": round(EVERY_S, 6)}


@functools.cache
def _nearest_index():
    """The compiled search (numba, made on first use): (Q,) for each query i the first j where
    (q_sq[i] + ref_sq[j]) - 2 prod[i, j] is least, as numpy's argmin takes it (the first NaN where
    there is one), prod (Q, M) float32 the queries' products with the reference frames."""
    from numba import njit
    return njit(cache=True, nogil=True)(_first_least)


def _first_least(q_sq, ref_sq, prod):
    out = np.zeros(len(q_sq), dtype=np.intp)
    for i in range(len(q_sq)):
        best = np.inf
        for j in range(len(ref_sq)):
            d = (q_sq[i] + ref_sq[j]) - 2.0 * np.float64(prod[i, j])
            if np.isnan(d):
                out[i] = j
                break
            if d < best or j == 0:
                best, out[i] = d, j
    return out
