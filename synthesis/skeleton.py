"""Skeleton topology, rest offsets and BVH channel layout."""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
CHANNEL_NAMES = POSITION_CHANNELS + ROTATION_CHANNELS
_WORD = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")


def name_words(name: str) -> set[str]:
    """Lower-case words of a joint name in any style ('LeftFoot', 'foot_l', 'mixamorig:LeftFoot')."""
    return {w.lower() for w in _WORD.findall(name.split(":")[-1])}


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy as BVH describes it.

    names: joint names, parents before children (BVH order).
    parents: (J,) index of each joint's parent, -1 for the root.
    offsets: (J, 3) rest translation of each joint in its parent's frame, file units (usually cm).
    channels: per joint, the channel names in the order the file stores them.
    end_sites: (E,) parent joint index of each End Site; end_offsets: (E, 3) their offsets.

    A position channel on any joint, the root included, *replaces* that component of the
    joint's OFFSET; it is never added to it.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_sites: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    end_offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self) -> None:
        object.__setattr__(self, "parents", np.asarray(self.parents, dtype=int))
        object.__setattr__(self, "offsets", np.asarray(self.offsets, dtype=float).reshape(-1, 3))
        object.__setattr__(self, "end_sites", np.asarray(self.end_sites, dtype=int).reshape(-1))
        object.__setattr__(self, "end_offsets", np.asarray(self.end_offsets, dtype=float).reshape(-1, 3))
        n = len(self.names)
        if not (len(self.parents) == len(self.offsets) == len(self.channels) == n):
            raise ValueError("names, parents, offsets and channels must have one entry per joint")
        if n == 0 or self.parents[0] != -1 or np.any(self.parents[1:] >= np.arange(1,
                                                                                   n)) or np.any(self.parents[1:] < 0):
            raise ValueError("joints must be ordered parents first, with a single root at index 0")
        for name, chans in zip(self.names, self.channels):
            bad = [c for c in chans if c not in CHANNEL_NAMES]
            if bad or len(set(chans)) != len(chans):
                raise ValueError(f"joint {name!r}: invalid channel list {chans}")

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @cached_property
    def n_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    @cached_property
    def channel_start(self) -> np.ndarray:
        """(J,) index of each joint's first column in a frame's channel vector."""
        return np.concatenate([[0], np.cumsum([len(c) for c in self.channels])[:-1]]).astype(int)

    @cached_property
    def rotation_layout(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Axis sequence (e.g. 'ZXY', intrinsic) -> (joint indices, (n, len(seq)) channel columns)."""
        groups: dict[str, tuple[list[int], list[list[int]]]] = {}
        for j, chans in enumerate(self.channels):
            cols = [self.channel_start[j] + i for i, c in enumerate(chans) if c in ROTATION_CHANNELS]
            if not cols:
                continue
            seq = "".join(chans[i - self.channel_start[j]][0] for i in cols)
            groups.setdefault(seq, ([], []))
            groups[seq][0].append(j)
            groups[seq][1].append(cols)
        return {s: (np.array(j), np.array(c)) for s, (j, c) in groups.items()}

    @cached_property
    def position_layout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Flat (joint, axis, column) arrays of every position channel."""
        joints, axes, cols = [], [], []
        for j, chans in enumerate(self.channels):
            for i, c in enumerate(chans):
                if c in POSITION_CHANNELS:
                    joints.append(j)
                    axes.append("XYZ".index(c[0]))
                    cols.append(self.channel_start[j] + i)
        return np.array(joints, dtype=int), np.array(axes, dtype=int), np.array(cols, dtype=int)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}; joints are {', '.join(self.names)}") from None

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    def is_below(self, j: int, ancestor: int, inclusive: bool = False) -> bool:
        """Whether joint j lies below `ancestor` in the hierarchy (or is it, with inclusive=True)."""
        j = int(j) if inclusive else int(self.parents[j])
        while j >= 0:
            if j == ancestor:
                return True
            j = int(self.parents[j])
        return False

    def chain(self, ancestor: int, descendant: int) -> list[int]:
        """Joints from ancestor (exclusive) down to descendant (inclusive)."""
        path = []
        j = descendant
        while j != ancestor:
            if j < 0:
                raise ValueError(f"{self.names[ancestor]} is not an ancestor of {self.names[descendant]}")
            path.append(j)
            j = int(self.parents[j])
        return path[::-1]

    def find_pair(self, part: set[str], exclude: set[str] = frozenset()) -> tuple[int, int]:
        """(left, right) indices of the joints whose names have a word in `part`, none in
        `exclude`, and a side word ('l'/'left', 'r'/'right'). ValueError unless exactly one each."""
        found: dict[str, list[int]] = {"left": [], "right": []}
        for j, name in enumerate(self.names):
            words = name_words(name)
            if not words & part or words & exclude:
                continue
            if words & {"l", "left"}:
                found["left"].append(j)
            elif words & {"r", "right"}:
                found["right"].append(j)
        if len(found["left"]) != 1 or len(found["right"]) != 1:
            raise ValueError(f"no unique left/right joints named like {sorted(part)} among {self.names}")
        return found["left"][0], found["right"][0]

    def same_topology(self, other: "Skeleton") -> bool:
        return self.names == other.names and np.array_equal(self.parents, other.parents)

    def replace(self, **changes) -> "Skeleton":
        fields = dict(names=self.names, parents=self.parents, offsets=self.offsets, channels=self.channels,
                      end_sites=self.end_sites, end_offsets=self.end_offsets)
        fields.update(changes)
        return Skeleton(**fields)
