"""BVH reading and writing.

What this reader accepts, and why each point matters (each is a bug users of other parsers report):
- any subset and order of the six channels per joint; each joint's rotation channels give its
  own intrinsic Euler sequence (e.g. ``Zrotation Xrotation Yrotation`` is R = Rz Rx Ry);
- position channels on any joint replace the matching OFFSET component, the root's included
  (the root OFFSET is *not* added to the root position);
- End Sites are kept with their offsets; joint names may contain ``:``, ``-``, ``.``;
- CRLF or LF line endings, tabs, scientific notation.
Anything else raises :class:`BVHError` naming the file and line and what was expected.
"""
from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.atomic import write_text
from core.commands import CommandError

from .motion import Motion
from .skeleton import CHANNEL_NAMES, Skeleton

_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}


class BVHError(CommandError, ValueError):
    """A BVH file is malformed. ``path`` and ``line`` (1-based, or None) say where."""

    def __init__(self, path: str | os.PathLike | None, line: int | None, message: str):
        self.path = str(path) if path is not None else "<bvh>"
        self.line = line
        self.message = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


class _Tokens:
    """Whitespace tokens of the HIERARCHY part, each with its line number."""

    def __init__(self, path: str, end_line: int):
        self.path = path
        self.items: list[tuple[str, int]] = []
        self.pos = 0
        self.end_line = end_line  # the MOTION line, where an unfinished hierarchy is noticed

    def fail(self, message: str, line: int | None = None) -> BVHError:
        if line is None:
            line = self.items[self.pos][1] if self.pos < len(self.items) else self.end_line
        return BVHError(self.path, line, message)

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None

    def next(self, expected: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise self.fail(f"the hierarchy ends before MOTION (is a '}}' missing?); expected {expected}")
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok.upper() != word.upper():
            raise BVHError(self.path, line, f"expected {word!r}, got {tok!r}")
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise BVHError(self.path, line, f"expected a number for {what}, got {tok!r}") from None
        if not math.isfinite(value):
            raise BVHError(self.path, line, f"expected a finite number for {what}, got {tok!r}")
        return value


def _decode(data: bytes, path: str) -> list[str]:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise BVHError(path, line, "expected UTF-8 or ASCII text") from None
    return text.splitlines()


def read_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file into a :class:`Motion` (positions in file units, angles in degrees)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise BVHError(path, None, f"cannot read file: {err.strerror or err}") from None
    return parse_bvh(data, name=path.stem, path=str(path))


def parse_bvh(data: bytes | str, name: str = "", path: str = "<bvh>") -> Motion:
    """Parse BVH text or bytes; ``path`` is only used in error messages."""
    lines = _decode(data, path) if isinstance(data, bytes) else data.splitlines()
    motion_line = next((i for i, text in enumerate(lines) if text.strip().upper() == "MOTION"), None)
    if motion_line is None:
        raise BVHError(path, len(lines) or None, "expected a MOTION section after the HIERARCHY")
    tokens = _Tokens(path, motion_line + 1)
    for i, line in enumerate(lines[:motion_line]):
        for tok in line.replace("{", " { ").replace("}", " } ").split():
            tokens.items.append((tok, i + 1))
    skeleton = _parse_hierarchy(tokens)
    channels, fps = _parse_motion(lines, motion_line, skeleton, path)
    return Motion(skeleton, channels, fps, name)


def _parse_hierarchy(t: _Tokens) -> Skeleton:
    t.expect("HIERARCHY")
    tok, line = t.next("'ROOT'")
    if tok.upper() != "ROOT":
        raise BVHError(t.path, line, f"expected 'ROOT', got {tok!r}")
    h = _Hierarchy(t)
    h.joint(-1, line)
    if t.peek() is not None:
        tok, tline = t.next("")
        if tok.upper() == "ROOT":
            raise BVHError(t.path, tline, "more than one ROOT; this reader supports one skeleton per file")
        raise BVHError(t.path, tline, f"expected 'MOTION' after the root's closing brace, got {tok!r}")
    return Skeleton(tuple(h.names), np.array(h.parents), np.array(h.offsets), tuple(h.channels),
                    np.array(h.end_parents, dtype=int), np.array(h.end_offsets).reshape(-1, 3))


@dataclass
class _Hierarchy:
    """The joints read so far from a HIERARCHY section, in file order."""

    t: _Tokens
    names: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    offsets: list[list[float]] = field(default_factory=list)
    channels: list[tuple[str, ...]] = field(default_factory=list)
    end_parents: list[int] = field(default_factory=list)
    end_offsets: list[list[float]] = field(default_factory=list)

    def joint_name(self, line: int) -> str:
        t, parts = self.t, []
        while t.peek() is not None and t.peek() != "{" and t.items[t.pos][1] == line:
            parts.append(t.next("a joint name")[0])
        if not parts:
            raise t.fail("expected a joint name")
        name = " ".join(parts)
        if name in self.names:
            raise BVHError(t.path, line, f"joint name {name!r} is used twice")
        return name

    def joint(self, parent: int, line: int) -> None:
        """A ROOT or JOINT block and everything in it."""
        t = self.t
        name = self.joint_name(line)
        index = len(self.names)
        self.names.append(name)
        self.parents.append(parent)
        t.expect("{")
        t.expect("OFFSET")
        self.offsets.append([t.number(f"OFFSET of {name}") for _ in range(3)])
        self.channels.append(self.joint_channels(name) if (t.peek() or "").upper() == "CHANNELS" else ())
        while True:
            tok, tline = t.next("'JOINT', 'End Site' or '}'")
            up = tok.upper()
            if up == "}":
                return
            if up == "JOINT":
                self.joint(index, tline)
            elif up == "END":
                self.end_site(index, name)
            elif up == "ROOT":
                raise BVHError(t.path, tline, "a second ROOT inside a joint; expected 'JOINT', 'End Site' or '}'")
            else:
                raise BVHError(t.path, tline, f"unknown keyword {tok!r}; expected 'JOINT', 'End Site' or '}}'")

    def joint_channels(self, name: str) -> tuple[str, ...]:
        t = self.t
        _, cline = t.next("CHANNELS")
        count_tok, nline = t.next("a channel count")
        if not count_tok.isdigit() or int(count_tok) > 6:
            raise BVHError(t.path, nline, f"expected a channel count from 0 to 6 for {name}, got {count_tok!r}")
        found = []
        for _ in range(int(count_tok)):
            ctok, cl = t.next(f"{count_tok} channel names for {name}")
            if ctok.lower() not in _CHANNEL_LOOKUP:
                raise BVHError(t.path, cl, f"expected a channel name ({', '.join(CHANNEL_NAMES)}), got {ctok!r}")
            found.append(_CHANNEL_LOOKUP[ctok.lower()])
        if len(set(found)) != len(found):
            raise BVHError(t.path, cline, f"joint {name}: a channel is listed twice")
        return tuple(found)

    def end_site(self, index: int, name: str) -> None:
        t = self.t
        site_tok, sline = t.next("'Site'")
        if site_tok.upper() != "SITE":
            raise BVHError(t.path, sline, f"expected 'Site' after 'End', got {site_tok!r}")
        t.expect("{")
        t.expect("OFFSET")
        self.end_parents.append(index)
        self.end_offsets.append([t.number(f"End Site OFFSET of {name}") for _ in range(3)])
        t.expect("}")


def _header_value(lines: list[str], i: int, key: str, path: str) -> str:
    if i >= len(lines):
        raise BVHError(path, i, f"expected a '{key}' line")
    line = lines[i].strip()
    if not line.lower().startswith(key.lower()):
        raise BVHError(path, i + 1, f"expected '{key} <value>', got {line[:40]!r}")
    return line[len(key):].strip()


MAX_VALUE = 1e6


def _parse_motion(lines: list[str], motion_line: int, sk: Skeleton, path: str) -> tuple[np.ndarray, float]:
    i = motion_line + 1
    frames_txt = _header_value(lines, i, "Frames:", path)
    if not (frames_txt.isascii() and frames_txt.isdigit()):  # str.isdigit takes '²' too, which int() refuses
        raise BVHError(path, i + 1, f"expected a whole number of frames, got {frames_txt!r}")
    n_frames = int(frames_txt)
    if n_frames == 0:
        raise BVHError(path, i + 1, "the file has zero frames; expected at least one")
    ft_txt = _header_value(lines, i + 1, "Frame Time:", path)
    try:
        frame_time = float(ft_txt)
    except ValueError:
        raise BVHError(path, i + 2, f"expected a number for Frame Time, got {ft_txt!r}") from None
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise BVHError(path, i + 2, f"expected a positive Frame Time in seconds, got {ft_txt!r}")
    first = i + 2
    body = lines[first:]
    last = len(body)
    while last > 0 and not body[last - 1].strip():
        last -= 1
    values = _well_formed_values(body[:last], n_frames, sk.n_channels)
    if values is None:  # something is wrong: the slow reading names the line and the value
        values = _checked_values(body[:last], n_frames, sk.n_channels, first=first, path=path)
    return values, 1.0 / frame_time


def _well_formed_values(rows: list[str], n_frames: int, n_ch: int) -> np.ndarray | None:
    """(n_frames, n_ch) the frame lines' values where every line holds n_ch finite numbers of a
    motion capture's size, else None. numpy's C reader (loadtxt) takes half the time of splitting
    each line in Python; it passes over blank lines, which the line count catches."""
    if n_ch == 0 or len(rows) != n_frames:
        return None
    try:
        values = np.loadtxt(rows, dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        return None
    if values.shape != (n_frames, n_ch) or not (np.abs(values) <= MAX_VALUE).all():  # NaN fails too
        return None
    return values


def _checked_values(body: list[str], n_frames: int, n_ch: int, *, first: int, path: str) -> np.ndarray:
    """The frame lines' values, or BVHError naming the first line that is not n_ch finite numbers."""
    rows = [row.split() for row in body]
    if len(rows) < n_frames:
        raise BVHError(path, first + len(rows) or None,
                       f"motion block is truncated: expected {n_frames} frame lines, found {len(rows)}")
    if len(rows) > n_frames:
        raise BVHError(path, first + n_frames + 1,
                       f"expected {n_frames} frame lines as 'Frames:' says, found more")
    for k, row in enumerate(rows):
        if len(row) != n_ch:
            raise BVHError(path, first + k + 1, f"expected {n_ch} values on this frame line, found {len(row)}")
    if n_ch == 0:
        return np.zeros((n_frames, 0))
    try:
        values = np.array(rows, dtype=np.float64)
    except ValueError:
        for k, row in enumerate(rows):
            for v in row:
                try:
                    float(v)
                except ValueError:
                    raise BVHError(path, first + k + 1, f"expected a number, got {v!r}") from None
        raise
    bad = ~np.isfinite(values)
    if bad.any():
        k, c = np.argwhere(bad)[0]
        raise BVHError(path, first + int(k) + 1,
                       f"expected finite numbers, got {rows[k][c]!r} (channel {c + 1})")
    # no capture holds a position of a million units or an angle of a million degrees; such a value
    # is a corrupt file, and later sums of squares of it overflow
    huge = np.abs(values) > MAX_VALUE
    if huge.any():
        k, c = np.argwhere(huge)[0]
        raise BVHError(path, first + int(k) + 1, f"a value of {rows[k][c]} (channel {c + 1}) is no motion capture "
                       f"value (at most {MAX_VALUE:.0e} in size)")
    return values


def _format_number(x: float) -> str:
    return f"{x:.6f}"


def bvh_files(folder: str | os.PathLike) -> list[Path]:
    """A folder's BVH files (*.bvh, *.BVH, any case), in name order; hidden files (a copy's
    leftovers) are not takes. Raises BVHError for a name with a tab, a newline or another control
    character (a take's name becomes a walker's, in tables and file names), and when there is none."""
    folder = Path(folder)
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".bvh" and not p.name.startswith(".")
                   and p.is_file()) if folder.is_dir() else []
    odd = [p.name for p in paths if any(ord(c) < 32 or ord(c) == 127 for c in p.name)]
    if odd:
        raise BVHError(folder, None, f"file names with a tab, newline or other control character: "
                       f"{', '.join(map(repr, odd))}; rename them (a take's name becomes its walker's)")
    if not paths:
        raise BVHError(folder, None, "no .bvh files in this folder")
    stems = [p.stem for p in paths]
    twice = sorted({s for s in stems if stems.count(s) > 1})
    if twice:
        raise BVHError(folder, None,
                       f"two files for one take name: {', '.join(p.name for p in paths if p.stem in twice)}; "
                       "a take's name is its file's without the extension: rename one")
    return paths


def read_bvh_folder(folder: str | os.PathLike) -> list[Motion]:
    """Every BVH file of a folder (:func:`bvh_files`), in name order. Raises BVHError naming every
    file that cannot be read (not only the first), or when there is none."""
    folder = Path(folder)
    paths = bvh_files(folder)
    motions, errors = [], []
    for p in paths:
        try:
            motions.append(read_bvh(p))
        except BVHError as err:
            errors.append(str(err))
    if errors:
        raise BVHError(folder, None, f"{len(errors)} of {len(paths)} BVH files cannot be read: " + "; ".join(errors))
    return motions


def write_bvh(motion: Motion, path: str | os.PathLike) -> None:
    """Write a motion as BVH, keeping each joint's channel order; numbers to 1e-6.

    Written under a temporary name in the same folder and renamed when complete, so a full disk or
    a kill never leaves a truncated file under the final name."""
    write_text(Path(path), bvh_text(motion), newline="\n")


def bvh_text(motion: Motion) -> str:
    sk = motion.skeleton
    out = io.StringIO()
    out.write("HIERARCHY\n")
    ends: dict[int, list[np.ndarray]] = {}
    for parent, off in zip(sk.end_sites, sk.end_offsets):
        ends.setdefault(int(parent), []).append(off)

    def off_text(off: np.ndarray) -> str:
        return " ".join(_format_number(v) for v in off)

    def write_joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        out.write(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {sk.names[j]}\n{pad}{{\n")
        out.write(f"{pad}\tOFFSET {off_text(sk.offsets[j])}\n")
        if sk.channels[j]:
            out.write(f"{pad}\tCHANNELS {len(sk.channels[j])} {' '.join(sk.channels[j])}\n")
        for c in sk.children(j):
            write_joint(c, depth + 1)
        for off in ends.get(j, []):
            out.write(f"{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {off_text(off)}\n{pad}\t}}\n")
        out.write(f"{pad}}}\n")

    write_joint(0, 0)
    out.write(f"MOTION\nFrames: {motion.n_frames}\nFrame Time: {1.0 / motion.fps:.10g}\n")
    if sk.n_channels:
        np.savetxt(out, motion.channels, fmt="%.6f", delimiter=" ")
    else:
        out.write("\n" * motion.n_frames)
    return out.getvalue()
