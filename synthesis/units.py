"""Length units of a capture: the unit each take is in, given by the lab (for every take, or by take-name
pattern for one rig in a pooled folder) or found from the walker's height."""
from __future__ import annotations

import fnmatch
from collections.abc import Mapping, Sequence

import numpy as np

from .joint_map import CaptureError

UP_AXES = ("x", "y", "z", "-x", "-y", "-z")  # a take's up axis, as a file may have it
UNITS = {"mm": 0.1, "cm": 1.0, "m": 100.0, "in": 2.54, "cmu": 2.54 / 0.45}  # cm per file unit
HEIGHT_CM = (90.0, 220.0)  # lowest foot point to top of head, walking: a child of four to a tall adult


def unit_for(name: str, unit: str | Mapping[str, str]) -> str:
    """A take's unit setting: `unit` itself, or from a table of take-name patterns (shell-style,
    ``child_*``) to units, the first pattern the name matches ('auto' where none does): one rig's
    takes in a pooled folder given their unit, the others' found."""
    if isinstance(unit, str):
        return unit
    return next((u for pattern, u in unit.items() if fnmatch.fnmatchcase(name, pattern)), "auto")


def parse_units(values: Sequence[str]) -> str | dict[str, str]:
    """The --unit options of a command: one UNIT for every take, or PATTERN=UNIT each (ValueError
    naming the one that is neither)."""
    table = {}
    for v in values:
        pattern, _, unit = v.rpartition("=")
        if unit not in ("auto", *UNITS) or (not pattern and "=" in v):
            raise ValueError(f"--unit {v}: expected a unit ({', '.join(('auto', *UNITS))}) or PATTERN=UNIT "
                             "(a take-name pattern such as 'child_*=in')")
        if not pattern:
            if len(values) > 1:
                raise ValueError(f"--unit {v}: with more than one --unit, each is PATTERN=UNIT")
            return unit
        table[pattern] = unit
    return table


def walker_unit(name: str, positions: np.ndarray, tips: dict, roles: dict, *, unit: str) -> tuple[str, float]:
    """The file's length unit and the walker's height (cm), lowest foot point to the top of the
    head (the head's End Site where it has one), median over frames; positions already +Y up."""
    head = [positions[:, roles["Head"], 1]] + ([tips[4][:, 1]] if tips.get(4) is not None else [])
    feet = [positions[:, roles[r], 1] for r in ("Foot_L", "Foot_R", "Toes_L", "Toes_R") if roles[r] is not None]
    feet += [tips[f][:, 1] for f in (16, 20) if tips.get(f) is not None]
    height = float(np.median(np.max(head, axis=0) - np.min(feet, axis=0)))
    if unit == "auto":
        fits = [u for u, cm in UNITS.items() if HEIGHT_CM[0] <= height * cm <= HEIGHT_CM[1]]
        give = (f"give the unit: --unit UNIT (build_stimuli, exaggerate) or the protocol's unit, or for these takes "
                f"alone --unit '{name or 'NAME'}*=UNIT' beside the others'")
        if not fits:
            raise CaptureError(f"{name or 'walk'}: the walker is {height:.4g} file units tall (lowest foot point to "
                               f"the top of the head), which is a person's {HEIGHT_CM[0] / 100:g}-"
                               f"{HEIGHT_CM[1] / 100:g} m in none of the units {', '.join(UNITS)}; {give}")
        if len(fits) > 1:
            heights = " or ".join(f"{height * UNITS[u] / 100:.2f} m in {u}" for u in fits)
            raise CaptureError(f"{name or 'walk'}: the walker is {height:.4g} file units tall (lowest foot "
                               f"point to the top of the head), which is {heights}: the unit cannot be told; {give}")
        unit = fits[0]
    if unit not in UNITS:
        raise CaptureError(f"{name or 'walk'}: the unit must be one of {', '.join(UNITS)}, got {unit!r}")
    return unit, height * UNITS[unit]
