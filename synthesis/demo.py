"""A built-in, synthetic walker population: the default data, so everything runs offline.

These are *procedural* walks, not motion capture. Each walker is a set of periodic joint-angle
curves through published normal-gait values (sagittal hip, knee and ankle angles after Perry &
Burnfield, "Gait Analysis", 2010, and Winter, "Biomechanics and Motor Control of Human
Movement", 2009: hip +30 deg flexion at heel strike to -10 deg extension at 50 % of the cycle,
knee 5 deg at strike, about 18 deg in loading response, 60 deg peak in swing, ankle 10 deg
dorsiflexion late in stance, 15-20 deg plantarflexion at toe-off; pelvis tilt, obliquity and
rotation of a few degrees; about 2 cm of lateral pelvis travel; the vertical bob follows from
keeping the lowest point of the body on the floor). Individual
variation: cadence, amplitude and offset of each curve, arm swing, trunk lean, toe-out, step width,
pelvis motion and body size. Each walk starts from standing, walks straight on the floor in a
random direction for several cycles and stops, like a real overground take. The body travels by
what its weight-bearing (lowest) foot point moves backward, frame by frame, so stance feet stay
planted on the floor.

Skeleton: Y up; joint rotations Zrotation Xrotation Yrotation; centimetres; 30 fps.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from .contacts import heel
from .figure import END_JOINTS, TEMPLATE, TEMPLATE_ENDS, figure_skeleton
from .joint_map import FIGURE_NAMES
from .motion import Motion
from .pose import Pose
from .skeleton import Skeleton


def demo_skeleton(scale: float = 1.0) -> Skeleton:
    """The demo walkers' skeleton: the figure's template (a 1.7 m figure), lengths scaled by `scale`."""
    return figure_skeleton(TEMPLATE * scale, TEMPLATE_ENDS * scale)


def _periodic(points: list[tuple[float, float]]):
    """A periodic cubic spline through (phase in [0, 1), value) points."""
    phase = np.array([p for p, _ in points] + [points[0][0] + 1.0])
    value = np.array([v for _, v in points] + [points[0][1]])
    return CubicSpline(phase, value, bc_type="periodic")


# sagittal angles in degrees over one cycle from heel strike of the same leg
_HIP = _periodic([(0.0, 30), (0.1, 27), (0.3, 10), (0.5, -10), (0.6, -4), (0.75, 20), (0.87, 33)])
_KNEE = _periodic([(0.0, 5), (0.15, 18), (0.4, 3), (0.6, 38), (0.73, 62), (0.86, 33), (0.96, 4)])
_ANKLE = _periodic([(0.0, 0), (0.07, -6), (0.45, 10), (0.62, -18), (0.75, 0), (0.9, 2)])


class _Walker:
    """One walker's individual parameters, drawn from a generator."""

    def __init__(self, rng: np.random.Generator):
        n = rng.normal
        self.size = float(np.clip(n(1.0, 0.05), 0.88, 1.12))
        self.hip_amp, self.hip_off = np.clip(n(1, 0.12), 0.7, 1.3), n(0, 3)
        # seconds per cycle: longer legs and wider swings swing slower (pendulum-like), plus a personal tempo
        self.cycle = 1.08 * np.sqrt(self.size * self.hip_amp) * np.exp(n(0, 0.04))
        self.knee_amp, self.ankle_amp = np.clip(n(1, 0.1), 0.75, 1.25), np.clip(n(1, 0.15), 0.6, 1.4)
        self.arm_amp = float(np.clip(n(1, 0.35), 0.2, 2.0))
        self.arm_off, self.elbow = n(0, 4), rng.uniform(10, 35)
        self.pelvis_rot, self.pelvis_obl, self.pelvis_tilt = n(5, 1.5), n(4, 1.2), n(3, 2)
        self.sway = np.clip(n(2.0, 0.6), 0.5, 4)
        self.lean, self.head = n(3, 3), n(-2, 4)
        self.toe_out, self.width = n(6, 4), n(2, 1.5)
        self.trunk_rot = np.clip(n(0.6, 0.2), 0, 1.2)
        self.heading = rng.uniform(-np.pi, np.pi)
        self.start = rng.normal(0, 100, size=2)


def _joint_angles(w: _Walker, phase: np.ndarray, amp: np.ndarray) -> np.ndarray:
    """(F, J, 3) local (Z, X, Y) Euler angles in degrees; amp (F,) in [0, 1] fades from standing."""
    f = len(phase)
    ang = np.zeros((f, len(FIGURE_NAMES), 3))
    two_pi = 2 * np.pi
    for side, shift, sign in (("L", 0.0, 1.0), ("R", 0.5, -1.0)):
        ph = (phase + shift) % 1.0
        hip = _HIP(ph) * w.hip_amp + w.hip_off
        knee = _KNEE(ph) * w.knee_amp
        ankle = _ANKLE(ph) * w.ankle_amp
        arm = -15 * w.arm_amp * np.cos(two_pi * ph) + w.arm_off + 3
        elbow = w.elbow + 8 * w.arm_amp * (1 - np.cos(two_pi * ph)) / 2
        j = {n: FIGURE_NAMES.index(f"{n}_{side}") for n in ("UpperLeg", "LowerLeg", "Foot", "UpperArm", "LowerArm",
                                                            "Shoulder")}
        # X: positive moves a downward bone backward, so flexion of hip, shoulder, elbow is negative X
        ang[:, j["UpperLeg"], 1] = -amp * hip
        ang[:, j["UpperLeg"], 0] = sign * w.width * amp - sign * 2 * (1 - amp)
        ang[:, j["UpperLeg"], 2] = -sign * w.toe_out
        ang[:, j["LowerLeg"], 1] = amp * knee + (1 - amp) * 3
        ang[:, j["Foot"], 1] = -amp * ankle
        ang[:, j["UpperArm"], 1] = -amp * arm
        ang[:, j["UpperArm"], 0] = sign * 6
        ang[:, j["LowerArm"], 1] = -(amp * elbow + (1 - amp) * 12)
    hips, chest, neck, head = (FIGURE_NAMES.index(n) for n in ("Hips", "Chest", "Neck", "Head"))
    ang[:, hips, 0] = amp * w.pelvis_obl * np.sin(two_pi * (phase + 0.1))
    ang[:, hips, 1] = w.pelvis_tilt + amp * 1.5 * np.cos(2 * two_pi * phase)
    ang[:, hips, 2] = -amp * w.pelvis_rot * np.cos(two_pi * phase)
    ang[:, chest, 1] = w.lean - w.pelvis_tilt
    ang[:, chest, 2] = amp * w.pelvis_rot * (1 + w.trunk_rot) * np.cos(two_pi * phase)
    ang[:, chest, 0] = -0.6 * ang[:, hips, 0]
    ang[:, neck, 2] = -0.5 * ang[:, chest, 2] - 0.5 * ang[:, hips, 2]
    ang[:, head, 1] = w.head - w.lean / 2
    return ang


def _walk(w: _Walker, fps: float, cycles: float, ramp: float, *, name: str) -> Motion:
    sk = demo_skeleton(w.size)
    n = int(round(cycles * w.cycle * fps)) + 1
    t = np.arange(n) / fps
    total = t[-1]
    amp = np.clip(np.minimum(t, total - t) / (ramp * w.cycle), 0, 1)
    amp = amp * amp * (3 - 2 * amp)  # smooth start and stop
    phase = (t / w.cycle) % 1.0
    ang = _joint_angles(w, phase, amp)
    quat = Rotation.from_euler("ZXY", ang.reshape(-1, 3), degrees=True).as_quat().reshape(n, len(FIGURE_NAMES), 4)
    trans = np.broadcast_to(sk.offsets, (n, len(FIGURE_NAMES), 3)).copy()
    trans[:, 0, 0] = amp * w.sway * np.sin(2 * np.pi * phase) * w.size
    pose = Pose(sk, quat, trans, fps, name)
    pos = pose.positions(end_sites=True)
    # the body travels forward by exactly what the lowest foot point (the one bearing weight) moves
    # backward in place, so that point stands still on the floor: planted feet, and a body that
    # surges a little over them as real walkers do
    points = [pos[:, len(FIGURE_NAMES) + END_JOINTS.index(FIGURE_NAMES.index(f"Toes_{side}"))] for side in "LR"]
    for side in "LR":
        ankle, toes = pos[:, FIGURE_NAMES.index(f"Foot_{side}")], pos[:, FIGURE_NAMES.index(f"Toes_{side}")]
        points += [heel(ankle, toes), toes]
    points = np.stack(points, axis=1)  # (F, 6, 3): toe tips, heels, toes
    lowest = np.argmin(points[:-1, :, 1], axis=1)
    frames = np.arange(n - 1)
    step = -(points[frames + 1, lowest, 2] - points[frames, lowest, 2])
    travel = np.concatenate([[0.0], np.cumsum(np.maximum(step, 0.0))])
    # the lowest point of the body touches the floor in every frame; that gives the vertical bob
    trans[:, 0, 1] -= pos[:, :, 1].min(axis=1)
    heading = Rotation.from_rotvec([0.0, w.heading, 0.0])
    forward = heading.apply([0.0, 0.0, 1.0])
    trans[:, 0] = heading.apply(trans[:, 0]) + travel[:, None] * forward
    trans[:, 0, [0, 2]] += w.start
    quat[:, 0] = (heading * Rotation.from_quat(quat[:, 0])).as_quat()
    return Pose(sk, quat, trans, fps, name).to_motion()


def demo_walkers(n: int = 26, seed: int = 0, fps: float = 30.0, cycles: float = 6.0) -> list[Motion]:
    """`n` synthetic walkers (see the module notes), deterministic for a seed.

    Each is an overground take of `cycles` gait cycles, fading in from standing over the first
    cycle and out over the last, at `fps` frames per second, in centimetres, named demo_00, ...
    """
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    rng = np.random.default_rng(seed)
    walkers = [_Walker(rng) for _ in range(n)]
    return [_walk(w, fps, cycles, 1.0, name=f"demo_{i:02d}") for i, w in enumerate(walkers)]
