"""Which joints of a capture skeleton are the stick figure's (a joint map).

The figure's joints are named for their roles (see :mod:`synthesis.figure`). A skeleton's joints
are given roles by name, in the conventions of this project's data set (``UpperLeg_L``), CMU
(``LeftHip``, ``LeftKnee``, ``LeftCollar``; ``LeftUpLeg``, ``LowerBack``), MotionBuilder/HumanIK
and Vicon (``LeftUpLeg``, ``LeftLeg``, ``LeftShoulder``, ``LeftArm``, ``LeftForeArm``), Mixamo
(the same with a ``mixamorig:`` prefix), Xsens MVN (``RightUpperLeg``, ``RightShoulder`` the
clavicle, ``RightUpperArm``; its BVH ``RightCollar``, ``RightHip``), OptiTrack Motive (``LThigh``,
``LShin``, ``LUArm``, ``LFArm``, an asset-name prefix) and Unreal or Blender rigs (``thigh_l``,
``calf_l``, ``ball_l``, ``upperarm_l``, ``clavicle_l``, ``forearm.L``); and by structure where names
cannot say: the pelvis is where the legs meet, the chest where the arms meet, the spine the
pelvis's child towards the chest, the neck the chest's child towards the head (a zero-length joint
there carries the bone above it); and where a limb's names say nothing, its joints by the
hierarchy and the take's pose (:func:`by_structure`).
A lab's own map names any role's joint, and wins over what the names say.
"""
from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.commands import CommandError

from .skeleton import Skeleton

FIGURE_NAMES = ("Hips", "Spine", "Chest", "Neck", "Head",
                "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
                "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R",
                "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
                "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R")
FIGURE_PARENTS = (-1, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19)
END_JOINTS = (4, 8, 12, 16, 20)  # the figure's joints with an End Site: Head, Hand_L, Hand_R, Toes_L, Toes_R
# roles a skeleton may lack: the figure places them between their neighbours (toes only where the
# ankle has an End Site to go by)
FILLABLE = ("Spine", "Neck", "Shoulder_L", "Shoulder_R", "Toes_L", "Toes_R")
MISSING = "-"  # a lab's map says a role has no joint with this

# a joint name's base (side, prefix and separators taken out, lower case) -> limb part
_PARTS = {
    "UpperLeg": {"upperleg", "upleg", "thigh", "femur", "hip", "uleg"},
    "LowerLeg": {"lowerleg", "leg", "knee", "shin", "calf", "tibia", "lleg"},
    "Foot": {"foot", "ankle"},
    "Toes": {"toes", "toe", "toebase", "ball", "toe0", "toes0"},
    "Shoulder": {"clavicle", "collar", "collarbone"},
    "UpperArm": {"upperarm", "arm", "uarm", "humerus"},
    "LowerArm": {"lowerarm", "forearm", "elbow", "farm", "larm", "radius"},
    "Hand": {"hand", "wrist"},
}
_HEAD = {"head"}
_TIP = re.compile(r"(end|nub|top|tip|site)$", re.I)
_PREFIX = re.compile(r"^(?:bip0*1|skeleton\d*|character\d*|actor\d*|mixamorig\d*)[ _:.-]*", re.I)
_SIDE_FIRST = re.compile(r"^(left|right)[ _.-]?(.+)$", re.I)
_SIDE_LAST = re.compile(r"^(.+?)[ _.-]?(left|right)$|^(.+?)[ _.-]([lr])$", re.I)
_SIDE_LETTER = re.compile(r"^([LRlr])[ _.-]?(.+)$")
# Left and right are told over windows this long (seconds), which must agree; a window counts where
# its knees bend forward of the hip-ankle line by at least this share of the leg on average (set well
# below what walking gives, not tuned: every window of the 207 real takes here 0.078-0.24, the
# held-out third of the shared from 0.115, other performers' and CMU's from 0.078)
SIDE_WINDOW_S = 1.0
SIDE_CUE = 0.03


class CaptureError(CommandError, ValueError):
    """A take's skeleton, length unit or up axis cannot be told (the message says which and why)."""


class JointMapError(CaptureError):
    """A skeleton's joints cannot all be given a role of the figure."""


def _base(text: str) -> str:
    return re.sub(r"[^a-z0-9]", "", text.lower())


def split_name(name: str) -> tuple[str | None, str]:
    """(side 'L'/'R' or None, base) of a joint name: 'mixamorig:LeftUpLeg' -> ('L', 'upleg'),
    'thigh_l' -> ('L', 'thigh'), 'LUArm' -> ('L', 'uarm'), 'Hips' -> (None, 'hips'). A one-letter
    side is taken only where what is left names a limb part ('lowerback' is not a left 'owerback')."""
    text = _PREFIX.sub("", name.split(":")[-1].split("|")[-1])
    known = set().union(*_PARTS.values()) | {"hipjoint", "shoulder", "hand"}
    m = _SIDE_FIRST.match(text)
    if m and _base(m.group(2)):
        return m.group(1)[0].upper(), _base(m.group(2))
    m = _SIDE_LAST.match(text)
    if m:
        rest, side = (m.group(1), m.group(2)) if m.group(1) else (m.group(3), m.group(4))
        if _base(rest):
            return side[0].upper(), _base(rest)
    m = _SIDE_LETTER.match(text)
    if m and _base(m.group(2)) in known:
        return m.group(1).upper(), _base(m.group(2))
    return None, _base(text)


def read_joint_map(path: str | Path) -> dict[str, str | None]:
    """A lab's joint map: a TOML file with a [joints] table, figure role = "capture joint name"
    ("-" for a role the skeleton has no joint for). Raises JointMapError naming the file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise JointMapError(f"{path}: cannot read the joint map ({err.strerror or err})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise JointMapError(f"{path}: not a TOML file ({err})") from None
    table = data.get("joints")
    if not isinstance(table, dict) or set(data) - {"joints"}:
        raise JointMapError(f"{path}: expected one [joints] table (figure role = \"joint name\"), got "
                            f"{', '.join(sorted(data)) or 'nothing'}")
    return check_joint_map(table, str(path))


def check_joint_map(table: Mapping, where: str = "joint_map") -> dict[str, str | None]:
    """The map with its roles and names checked; JointMapError naming the key that is wrong."""
    out = {}
    for role, joint in table.items():
        if role not in FIGURE_NAMES:
            raise JointMapError(f"{where}: {role!r} is not a role of the figure; roles are {', '.join(FIGURE_NAMES)}")
        # a map already checked says "none" as None: checking it again is a no-op
        joint = MISSING if joint is None else joint
        if not isinstance(joint, str) or not joint:
            raise JointMapError(f"{where}: {role} must be a joint name (or \"{MISSING}\" for none), got {joint!r}")
        if joint == MISSING and role not in FILLABLE:
            raise JointMapError(f"{where}: {role} cannot be missing; only {', '.join(FILLABLE)} can be filled in")
        out[role] = None if joint == MISSING else joint
    return out


def map_joints(skeleton: Skeleton, given: Mapping[str, str | None] | None = None,
               name: str = "", positions: np.ndarray | None = None, *, fps: float = 30.0) -> dict[str, int | None]:
    """Figure role -> joint index in `skeleton` (None: filled in by the figure).

    given: a lab's map (role -> joint name, None for none), used before anything the names say, for
    a skeleton that has any of the joints it names (a take of another rig, with none of them, is
    mapped by its own names: a lab's map and the shared takes pool); one that has some but not all
    is refused naming the joint it lacks.
    positions: (F, J, 3) the take's joint positions at `fps` (Hz); where names leave a limb's joints
    unknown, they are found by structure from them (:func:`by_structure`).
    Raises JointMapError naming the roles that could not be placed and the joints there are.
    """
    sk = skeleton
    label = name or "walk"
    given = check_joint_map(given or {}, f"{label}: joint map")
    named = {r: j for r, j in given.items() if j is not None}
    present = [r for r, j in named.items() if j in sk.names]
    # a lab's map is for its own rig: a take of another (the shared sample's) goes by its names
    if named and not present:
        given = {}
    roles: dict[str, int | None] = {}
    for role, joint in given.items():
        if joint is None:
            roles[role] = None
            continue
        if joint not in sk.names:
            raise JointMapError(f"{label}: the joint map gives {role} = {joint!r}, which is not a joint of it (it has "
                                f"{', '.join(repr(named[r]) for r in present)} of the map's joints, so the "
                                f"map is taken "
                                f"to be for its rig); its joints are {', '.join(sk.names)}")
        roles[role] = sk.names.index(joint)
    split = [split_name(n) for n in sk.names]
    for side in "LR":
        _limbs(sk, split, side, roles)
    heads = [j for j, (_, base) in enumerate(split) if base in _HEAD]
    if "Head" not in roles and heads:  # by name before structure, whose farthest joint may be a tip (HeadTop_End)
        roles["Head"] = min(heads)
    limbs = [f"{p}_{s}" for p in ("UpperLeg", "LowerLeg", "Foot", "UpperArm", "LowerArm", "Hand") for s in "LR"]
    if positions is not None and any(r not in roles for r in limbs + ["Head"]):
        for role, j in by_structure(sk, positions, fps, label).items():
            roles.setdefault(role, j)
    _torso(sk, split, roles)
    _check(sk, roles, label)
    return {r: roles.get(r) for r in FIGURE_NAMES}


def _limbs(sk: Skeleton, split, side: str, roles: dict) -> None:
    found: dict[str, list[int]] = {p: [] for p in _PARTS}
    shoulders = []
    for j, (s, base) in enumerate(split):
        if s != side:
            continue
        if base == "shoulder":
            shoulders.append(j)
        for part, words in _PARTS.items():
            if base in words:
                found[part].append(j)
    # 'LeftShoulder' is the clavicle where an arm joint follows it (MotionBuilder, Mixamo, Motive,
    # Xsens MVN), the upper arm where a collar joint comes before it (CMU, Xsens BVH, a
    # 'LeftClavicle') or the elbow is its child (a rig without clavicles: LeftShoulder, LeftElbow)
    for j in shoulders:
        below_arm = any(sk.is_below(a, j) for a in found["UpperArm"])
        elbow_next = any(sk.parents[e] == j for e in found["LowerArm"])
        clavicle = below_arm or not (found["Shoulder"] or elbow_next)
        (found["Shoulder"] if clavicle else found["UpperArm"]).append(j)
    for part, joints in found.items():
        role = f"{part}_{side}"
        if role not in roles and joints:
            roles[role] = min(joints)  # the first in file order: the one nearest the body


def _torso(sk: Skeleton, split, roles: dict) -> None:
    legs = [roles.get(f"UpperLeg_{s}") for s in "LR"]
    if "Hips" not in roles and None not in legs:
        roles["Hips"] = _meet(sk, *legs)
    arms = [roles.get(f"Shoulder_{s}") if roles.get(f"Shoulder_{s}") is not None else roles.get(f"UpperArm_{s}")
            for s in "LR"]
    if "Chest" not in roles and None not in arms:
        roles["Chest"] = _meet(sk, *arms)
    hips, chest = roles.get("Hips"), roles.get("Chest")
    if hips is None or chest is None:
        return
    # the joints that carry the spine and neck bones: the hips' and the chest's own children
    # towards the chest and the head, whatever their length (CMU's lowerback and lowerneck)
    if "Spine" not in roles and sk.is_below(chest, hips):
        first = sk.chain(hips, chest)[0]
        roles["Spine"] = None if first == chest else first
    if "Head" not in roles:
        heads = [j for j, (s, base) in enumerate(split) if base in _HEAD and sk.is_below(j, chest)]
        if heads:
            roles["Head"] = min(heads)
    head = roles.get("Head")
    if "Neck" not in roles and head is not None and sk.is_below(head, chest):
        first = sk.chain(chest, head)[0]
        roles["Neck"] = None if first == head else first
    for role in ("Shoulder_L", "Shoulder_R"):
        roles.setdefault(role, None)
    for side in "LR":
        if f"Toes_{side}" not in roles and roles.get(f"Foot_{side}") is not None \
                and _has_end(sk, roles[f"Foot_{side}"]):
            roles[f"Toes_{side}"] = None


def body_left(up: np.ndarray, legs) -> np.ndarray:
    """(F, 3) the body's left at each frame, as long as the knees bend forward (a share of the leg).

    up: (F, 3) the body's up (pelvis to head); legs: each leg's (hip, knee, ankle) positions, (F, 3)
    each, in either order. Forward is where the knees bend to (the knee ahead of the line from hip
    to ankle), which holds on any path, on a treadmill and in a loop, where the direction of travel
    does not; left is up x forward.
    """
    up = up / np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-12)
    ahead, lengths = np.zeros_like(up), []
    for hip, knee, ankle in legs:
        line = ankle - hip
        length = np.linalg.norm(line, axis=-1, keepdims=True)
        u = line / np.maximum(length, 1e-12)
        off = knee - hip
        ahead = ahead + off - u * np.sum(off * u, axis=-1, keepdims=True)
        lengths.append(length)
    leg = max(float(np.median(np.concatenate(lengths))), 1e-12)
    return np.cross(up, ahead) / (len(legs) * leg)


def side_votes(a: np.ndarray, b: np.ndarray, left: np.ndarray, fps: float) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Whether point a lies to the body's left of point b, window by window (SIDE_WINDOW_S long):
    +1 where it does, -1 where it lies to the right, 0 where the window has no cue; and each
    window's first and last frame. a, b: (F, 3) two points across the body (the hips, the
    shoulders); left: (F, 3) from :func:`body_left`.
    """
    across = a - b
    across = across / np.maximum(np.linalg.norm(across, axis=-1, keepdims=True), 1e-12)
    score = np.sum(left * across, axis=-1)  # per frame, a share of the leg
    n, frames = max(1, int(round(SIDE_WINDOW_S * fps))), len(score)
    starts = list(range(0, max(frames - n // 2, 1), n))
    bounds = [(s, (starts[i + 1] if i + 1 < len(starts) else frames) - 1) for i, s in enumerate(starts)]
    mean = np.array([score[s:e + 1].mean() for s, e in bounds])
    votes = np.where(np.abs(mean) >= SIDE_CUE, np.sign(mean), 0.0)
    if not votes.any():  # no window walks: the whole take decides
        votes[:] = np.sign(score.mean())
    return votes, bounds


def windows_text(votes: np.ndarray, bounds, vote: float, fps: float) -> str:
    """The windows of :func:`side_votes` that voted `vote`, as seconds into the take (four at most)."""
    spans = [bounds[i] for i in np.flatnonzero(votes == vote)]
    return ", ".join(f"{s / fps:.1f}-{(e + 1) / fps:.1f} s" for s, e in spans[:4]) + (" ..." if len(spans) > 4 else "")


def by_structure(sk: Skeleton, positions: np.ndarray, fps: float = 30.0, name: str = "") -> dict[str, int | None]:
    """Roles found from the hierarchy and the take's pose alone, or {} where it is not a body's:
    the pelvis is the first joint from the root with three branches (the spine the one with most
    joints, the legs the next two), the chest the first such joint up the spine (the arms the two of
    its branches most alike in joints and bone lengths, the head the other reaching farthest from the
    pelvis in the median pose). Along a leg from the pelvis: hip, knee, ankle, toes; along an arm
    back from the hand (where it branches into fingers, or ends): wrist, elbow, shoulder, clavicle.
    Joints at one place (zero-length ones) count as one. Left and right: :func:`side_votes` over
    the take (positions (F, J, 3) at `fps` Hz); a take whose windows disagree raises JointMapError
    naming it and them."""
    tree = _Tree.of(sk, positions)
    found = _body_limbs(tree)
    if found is None:
        return {}
    pelvis, chest, legs, arms, head_path = found
    left = body_left(positions[:, head_path[-1]] - positions[:, pelvis],
                     [tuple(positions[:, g[i][-1]] for i in (1, 2, 3)) for g in legs])
    leg_of = _sides(sk, positions, left, fps, name=name, what="leg", limbs=legs, joint=1)
    arm_of = _sides(sk, positions, left, fps, name=name, what="arm", limbs=arms, joint=-3)
    return _roles(tree, pelvis, chest, legs, arms=arms, head_path=head_path, leg_of=leg_of, arm_of=arm_of)


@dataclass(frozen=True, eq=False)
class _Tree:
    """A skeleton with its take's median pose (J, 3), each joint's children and subtree size."""

    sk: Skeleton
    pose: np.ndarray
    kids: list
    size: np.ndarray

    @classmethod
    def of(cls, sk: Skeleton, positions: np.ndarray) -> "_Tree":
        size = np.ones(sk.n_joints, dtype=int)
        for j in range(sk.n_joints - 1, 0, -1):
            size[sk.parents[j]] += size[j]
        return cls(sk, np.median(positions, axis=0), [sk.children(j) for j in range(sk.n_joints)], size)

    def fork(self, j: int) -> int | None:
        """The first joint from j down with three branches, or None where a branch ends first."""
        while len(self.kids[j]) < 3:
            if len(self.kids[j]) != 1:
                return None
            j = self.kids[j][0]
        return j

    def path(self, j: int, start: int) -> list[int]:
        """From j down to the leaf of its subtree farthest from `start`."""
        sk, pose = self.sk, self.pose
        below = [k for k in range(j, sk.n_joints) if sk.is_below(k, j, inclusive=True)]
        leaf = max((k for k in below if not self.kids[k]), key=lambda k: np.linalg.norm(pose[k] - pose[start]))
        return sk.chain(int(sk.parents[j]), leaf)

    def groups(self, start: int, chain: list[int]) -> list[list[int]]:
        """The chain's joints grouped where they lie at one place (zero-length bones)."""
        out, here = [[start]], self.pose[start]
        for k in chain:
            if np.linalg.norm(self.pose[k] - here) <= 1e-6 * (1 + np.abs(here).max()):
                out[-1].append(k)
            else:
                out.append([k])
                here = self.pose[k]
        return out


def _body_limbs(tree: _Tree):
    """(pelvis, chest, the two legs' and arms' joint groups, the head's path), or None where the
    hierarchy is not a body's."""
    pelvis = tree.fork(0)
    if pelvis is None:
        return None
    branches = sorted(tree.kids[pelvis], key=lambda k: -tree.size[k])
    chest = tree.fork(branches[0])
    if chest is None or len(branches) < 3:
        return None
    legs = [tree.groups(pelvis, tree.path(k, pelvis)) for k in branches[1:3]]
    tops = tree.kids[chest]
    if len(tops) < 3 or any(len(g) < 4 for g in legs):
        return None
    # the arms are the two branches most alike (as many joints, as long), whatever the pose; the
    # head the one of the others reaching farthest from the pelvis
    reach = {k: sum(np.linalg.norm(tree.sk.offsets[c]) for c in tree.path(k, chest)[1:]) for k in tops}
    pair = min(((a, b) for i, a in enumerate(tops) for b in tops[i + 1:]),
               key=lambda ab: (tree.size[ab[0]] != tree.size[ab[1]],
                               abs(reach[ab[0]] - reach[ab[1]]) / max(*map(reach.get, ab), 1e-12)))
    head_path = tree.path(max((k for k in tops if k not in pair),
                              key=lambda k: np.linalg.norm(tree.pose[tree.path(k, pelvis)[-1]] - tree.pose[pelvis])),
                          pelvis)
    arm_paths = [tree.path(k, chest) for k in pair]
    arms = []
    for p in arm_paths:
        hand = next((i for i, k in enumerate(p) if len(tree.kids[k]) > 1), len(p) - 1)
        arms.append(tree.groups(chest, p[:hand + 1]))
    if any(len(g) < 4 for g in arms):
        return None
    return pelvis, chest, legs, arms, head_path


def _sides(sk: Skeleton, positions: np.ndarray, left, fps: float, *, name: str, what: str, limbs: list,
           joint: int) -> tuple[str, str]:
    """'L' or 'R' for each of the two limbs, from where their joint `joint` lies."""
    votes, bounds = side_votes(positions[:, limbs[0][joint][-1]], positions[:, limbs[1][joint][-1]], left, fps)
    if (votes > 0).any() and (votes < 0).any():
        raise JointMapError(f"{name or 'walk'}: left and right cannot be told by structure: the {what} ending in "
                            f"{sk.names[limbs[0][-1][-1]]} is on the left at {windows_text(votes, bounds, 1, fps)} "
                            f"and on the right at {windows_text(votes, bounds, -1, fps)} (forward being where the "
                            "knees bend); name the sides in a joint map (docs/motion-capture.md)")
    return ("L", "R") if votes.sum() > 0 else ("R", "L")


def _roles(tree: _Tree, pelvis: int, chest: int, legs: list, *, arms: list, head_path: list[int], leg_of,
           arm_of) -> dict:
    """The figure's roles from the limbs found and their sides."""
    found: dict[str, int | None] = {"Hips": pelvis, "Chest": chest}
    ends = [h for h in head_path if not tree.kids[h] or np.any(tree.sk.end_sites == h)]
    head = ends[0] if ends else head_path[-1]
    if not tree.kids[head] and _TIP.search(tree.sk.names[head]) and int(tree.sk.parents[head]) in head_path:
        # a joint that only marks the top of the head (Mixamo's HeadTop_End) is no head
        head = int(tree.sk.parents[head])
    found["Head"] = head
    for i, g in enumerate(legs):
        s = leg_of[i]
        found.update({f"UpperLeg_{s}": g[1][-1], f"LowerLeg_{s}": g[2][-1], f"Foot_{s}": g[3][-1]})
        found[f"Toes_{s}"] = g[4][-1] if len(g) > 4 else None
    for i, g in enumerate(arms):
        s = arm_of[i]
        found.update({f"Hand_{s}": g[-1][0], f"LowerArm_{s}": g[-2][-1], f"UpperArm_{s}": g[-3][-1]})
        found[f"Shoulder_{s}"] = g[-4][-1] if g[-4][-1] != chest else None
    return found


def _check(sk: Skeleton, roles: dict, label: str) -> None:
    missing = [r for r in FIGURE_NAMES if r not in FILLABLE and roles.get(r) is None]
    for r in FILLABLE:
        roles.setdefault(r, None)
    if missing:
        raise JointMapError(f"{label}: cannot tell which joints are the figure's {', '.join(missing)} from the "
                            f"names {', '.join(sk.names)}; name them in a joint map ([joints] role = "
                            f"\"joint\"; exaggerate "
                            "--joint-map FILE or the protocol's joint_map; the feet alone: exaggerate --feet LEFT "
                            "RIGHT or the protocol's feet; docs/motion-capture.md)")
    wrong = []
    for f, role in enumerate(FIGURE_NAMES):
        j, p = roles[role], FIGURE_PARENTS[f]
        while p >= 0 and roles[FIGURE_NAMES[p]] is None:
            p = FIGURE_PARENTS[p]
        if j is not None and p >= 0 and not sk.is_below(j, roles[FIGURE_NAMES[p]]):
            wrong.append(f"{role} ({sk.names[j]}) is not below {FIGURE_NAMES[p]} ({sk.names[roles[FIGURE_NAMES[p]]]})")
    used = [j for j in roles.values() if j is not None]
    if len(set(used)) != len(used):
        twice = sorted({sk.names[j] for j in used if used.count(j) > 1})
        wrong.append(f"{', '.join(twice)} given two roles")
    for side in "LR":
        if roles[f"Toes_{side}"] is None and not _has_end(sk, roles[f"Foot_{side}"]):
            wrong.append(f"Toes_{side} is missing and {sk.names[roles[f'Foot_{side}']]} has no End Site to place it by")
    if wrong:
        raise JointMapError(f"{label}: the joints found for the figure do not form a body: {'; '.join(wrong)}; "
                            "correct them in a joint map (docs/motion-capture.md)")


def _meet(sk: Skeleton, a: int, b: int) -> int:
    """The lowest joint both a and b lie below."""
    up = set()
    j = int(sk.parents[a])
    while j >= 0:
        up.add(j)
        j = int(sk.parents[j])
    j = int(sk.parents[b])
    while j not in up:
        j = int(sk.parents[j])
        if j < 0:
            return 0
    return j


def _has_end(sk: Skeleton, j: int) -> bool:
    return bool(np.any(sk.end_sites == j)) or any(_has_end(sk, c) for c in sk.children(j))
