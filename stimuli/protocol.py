"""Study protocols: TOML files in protocols/, validated on load (every key: protocols/README.md)."""
from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path
from typing import Literal, Optional, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from core.commands import CommandError


class ProtocolError(CommandError, ValueError):
    """A protocol file is invalid; the message names the file, the key and what was expected."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class Study(_Section):
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""


class StimuliSpec(_Section):
    levels: list[Union[int, float]] = Field(min_length=1)
    targets: Union[int, list[str]] = 5
    display_rate: Union[int, float] = Field(60, ge=24, le=500)
    dataset: Literal["demo", "bandai-namco"] = "demo"
    demo_walkers: int = Field(26, ge=7, le=500)
    pose: Literal["tangent", "euler"] = "tangent"
    timing: Literal["registration", "stride"] = "registration"
    components: Union[int, float, None] = None
    feet: Optional[list[str]] = Field(None, min_length=2, max_length=2)
    joint_map: Optional[dict[str, str]] = None
    # one unit for every take, or take-name patterns to units (one rig's in a pooled folder)
    unit: Union[Literal["auto", "mm", "cm", "m", "in", "cmu"], dict[str, Literal["auto", "mm", "cm", "m", "in",
                                                                                 "cmu"]]] = "auto"
    up: Literal["auto", "x", "y", "z", "-x", "-y", "-z"] = "auto"
    fix_feet: bool = True
    fix_arms: bool = True
    extremes: Literal["flag", "refuse"] = "flag"
    seed: int = Field(0, ge=0)

    @field_validator("levels")
    @classmethod
    def _levels(cls, v):
        for m in v:
            if not -4 <= m <= 12:
                raise ValueError(f"each level m must lie in [-4, 12], got {m}")
        if len(set(v)) != len(v):
            raise ValueError("levels must not repeat")
        if len({f"{m:+g}" for m in v}) != len(v):
            raise ValueError("levels must differ in their first six significant digits (each names a stimulus file)")
        if 0 not in v:
            raise ValueError("levels must include 0: the distractors are shown as their m = 0 walks, and m = 0 is the "
                             "target as itself")
        return [float(m) for m in v]

    @field_validator("joint_map")
    @classmethod
    def _joint_map(cls, v):
        if v is not None:
            from synthesis.joint_map import JointMapError, check_joint_map
            try:
                check_joint_map(v, "joint_map")
            except JointMapError as err:
                raise ValueError(str(err)) from None
        return v

    @field_validator("targets")
    @classmethod
    def _targets(cls, v):
        if isinstance(v, int) and v < 1:
            raise ValueError("targets must be at least 1 (a count) or a list of walker names")
        if isinstance(v, list) and (not v or len(set(v)) != len(v)):
            raise ValueError("a list of targets must be non-empty, without repeats")
        return v

    @field_validator("components")
    @classmethod
    def _components(cls, v):
        if v is not None and not (isinstance(v, int) and v >= 1 or isinstance(v, float) and 0 < v < 1):
            raise ValueError("components must be a whole count >= 1 or a variance fraction in (0, 1)")
        return v


class Trial(_Section):
    distractors: int = Field(5, ge=1, le=11)
    fixation_s: Union[int, float] = Field(0.5, ge=0, le=10)
    target_s: Union[int, float] = Field(3.0, gt=0, le=60)
    blank_s: Union[int, float] = Field(0.5, ge=0, le=10)
    search_timeout_s: Union[int, float] = Field(60.0, ge=0, le=600)
    iti_s: Union[int, float] = Field(0.8, ge=0, le=30)
    response: Literal["until_correct", "single_choice"] = "until_correct"
    feedback: bool = False
    feedback_s: Union[int, float] = Field(0.6, ge=0, le=10)
    # a neutral mark on a click that does not end the trial, so the participant sees it was taken;
    # it says nothing of right or wrong, which keeps the paper's "until correct" as it was
    click_mark_s: Union[int, float] = Field(0.25, ge=0, le=2)


PAPER_LEVELS = [-4, -3, -2, -1, 0, 1, 2, 3, 4]
# the keys only the adaptive design reads (experiment.adaptive.AdaptiveSettings): a fixed design refuses them
ADAPTIVE_KEYS = ("trials", "fixed_levels", "burn_in", "fixed_share", "pick_among", "max_run", "draws")


class Design(_Section):
    """kind = "fixed": every target x level x repetition; "adaptive": `trials` main trials whose levels
    are chosen one by one from the stimuli's levels (experiment/adaptive.py, protocols/README.md)."""

    kind: Literal["fixed", "adaptive"] = "fixed"
    repetitions: int = Field(1, ge=1, le=50)
    practice_trials: int = Field(3, ge=0, le=50)
    break_every: int = Field(0, ge=0, le=1000)
    trials: int = Field(144, ge=1, le=2000)
    fixed_levels: list[Union[int, float]] = Field(default_factory=lambda: list(PAPER_LEVELS), min_length=1)
    burn_in: int = Field(9, ge=0, le=500)
    fixed_share: Union[int, float] = Field(0.25, ge=0, le=1)
    pick_among: int = Field(3, ge=1, le=50)
    max_run: int = Field(2, ge=1, le=50)
    draws: int = Field(256, ge=32, le=4096)

    @model_validator(mode="after")
    def _one_kind(self):
        given = self.model_fields_set
        if self.kind == "fixed":
            stray = [k for k in ADAPTIVE_KEYS if k in given]
            if stray:
                raise ValueError(f"design.{stray[0]} is a setting of the adaptive design; the fixed design (kind = "
                                 "\"fixed\", the default) shows every target x level x repetition: set kind = "
                                 "\"adaptive\" or leave it out")
        elif "repetitions" in given:
            raise ValueError("design.repetitions is the fixed design's; the adaptive design runs design.trials main "
                             "trials")
        if len(set(self.fixed_levels)) != len(self.fixed_levels):
            raise ValueError("design.fixed_levels must not repeat")
        return self


class Display(_Section):
    layout: Literal["grid", "circle"] = "grid"
    columns: int = Field(3, ge=1, le=12)
    cell_width_deg: Union[int, float] = Field(8.0, gt=0, le=60)
    cell_height_deg: Union[int, float] = Field(9.0, gt=0, le=60)
    eccentricity_deg: Union[int, float] = Field(8.0, gt=0, le=40)
    figure_height_deg: Union[int, float] = Field(6.0, gt=0, le=40)
    view_azimuth_deg: Union[int, float] = Field(45.0, ge=-180, le=180)
    bone_width_deg: Union[int, float] = Field(0.12, gt=0, le=2)
    joint_size_deg: Union[int, float] = Field(0.2, ge=0, le=2)
    boxes: bool = True
    background: list[Union[int, float]] = Field(default_factory=lambda: [0.5, 0.5, 0.5])
    figure_colour: list[Union[int, float]] = Field(default_factory=lambda: [1.0, 1.0, 1.0])
    language: Literal["en", "ja"] = "en"

    @field_validator("background", "figure_colour")
    @classmethod
    def _rgb(cls, v):
        if len(v) != 3 or not all(0 <= c <= 1 for c in v):
            raise ValueError("a colour is three numbers from 0 to 1 (red, green, blue)")
        return [float(c) for c in v]

    @model_validator(mode="after")
    def _figures_visible(self):
        ratio = contrast_ratio(self.figure_colour, self.background)
        if ratio < MIN_CONTRAST:
            raise ValueError(f"display.figure_colour {self.figure_colour} on display.background {self.background} has "
                             f"a luminance contrast ratio of {ratio:.2f} (WCAG's, 1 = none); the figures need at least "
                             f"{MIN_CONTRAST} to be seen")
        return self


MIN_CONTRAST = 1.5  # WCAG's large-text minimum is 3; white on the default grey is 4.0


def contrast_ratio(a: list[float], b: list[float]) -> float:
    """WCAG 2's contrast ratio of two sRGB colours (channels 0-1): (L1 + 0.05) / (L2 + 0.05), 1 to 21."""
    def luminance(c):
        c = np.asarray(c, dtype=float)
        lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
        return float(lin @ [0.2126, 0.7152, 0.0722])
    hi, lo = sorted((luminance(a), luminance(b)), reverse=True)
    return (hi + 0.05) / (lo + 0.05)


class Monitor(_Section):
    viewing_distance_cm: Union[int, float] = Field(57.0, gt=10, le=500)
    screen_width_cm: Union[int, float] = Field(53.0, gt=5, le=1000)
    expected_refresh_hz: Union[int, float, None] = Field(None, gt=20, le=500)


# where a participant of each recruiting platform is sent back to, and which URL parameters of a
# platform's study link identify them (the first is the participant's own ID)
PLATFORM_IDS = {"prolific": ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID"), "sona": ("id",),
                "mturk": ("workerId", "assignmentId", "hitId")}
PROLIFIC_COMPLETE = "https://app.prolific.com/submissions/complete?cc={code}"
_CODE = r"^[A-Za-z0-9_-]{1,64}$"


class Online(_Section):
    """How an exported study (export_online) meets its participants' recruiting platform."""

    platform: Literal["none", "prolific", "sona", "mturk"] = "none"
    completion_url: str = ""
    completed_code: str = Field("", pattern=r"^$|" + _CODE)
    aborted_code: str = Field("", pattern=r"^$|" + _CODE)
    screened_out_code: str = Field("", pattern=r"^$|" + _CODE)

    @model_validator(mode="after")
    def _reachable(self):
        url = self.completion_url
        if url and not url.startswith(("https://", "http://")):
            raise ValueError(f"online.completion_url {url!r}: a web address (https://...), with {{code}} where the "
                             "completion code goes (and for SONA {id} where the participant's id goes)")
        if self.platform == "prolific" and not self.completed_code:
            raise ValueError("online.platform = \"prolific\" needs completed_code (the study's completion code)")
        if self.platform == "mturk" and not self.completed_code:
            raise ValueError("online.platform = \"mturk\" needs completed_code (the code the worker pastes "
                             "into the HIT)")
        if self.platform == "sona" and "{id}" not in url:
            raise ValueError("online.platform = \"sona\" needs completion_url: the study's client-side completion URL "
                             "from SONA with {id} in place of its survey code (survey_code={id})")
        if url and "{code}" not in url and "{id}" not in url:
            raise ValueError(f"online.completion_url {url!r} has neither {{code}} nor {{id}}: the platform could not "
                             "tell a finished participant from another")
        return self

    def redirect(self) -> str:
        """The completion URL with {code} and {id} still to fill in ('' where nobody is sent back)."""
        return self.completion_url or (PROLIFIC_COMPLETE if self.platform == "prolific" else "")


class Protocol(_Section):
    """A validated protocol. `path` and `sha256` say which file it came from."""

    study: Study
    stimuli: StimuliSpec
    trial: Trial = Trial()
    design: Design = Design()
    display: Display = Display()
    monitor: Monitor = Monitor()
    online: Online = Online()
    path: str = ""
    sha256: str = ""

    @model_validator(mode="after")
    def _layout_fits(self):
        figures = self.trial.distractors + 1
        if self.display.layout == "grid" and figures % self.display.columns:
            raise ValueError(f"display.columns = {self.display.columns} does not divide the "
                             f"{figures} figures (trial.distractors + 1)")
        if self.design.kind == "adaptive":
            lacking = [m for m in self.design.fixed_levels if m not in self.stimuli.levels]
            if lacking:
                raise ValueError(f"design.fixed_levels {lacking} are not among stimuli.levels: every level a trial "
                                 "may show is a stimulus built beforehand")
            if len(self.stimuli.levels) < 5 or max(self.stimuli.levels) > 4:
                raise ValueError("the adaptive design chooses among stimuli.levels within -4..4, at least five of "
                                 "them (the paper's range; e.g. -4..4 in steps of 0.25)")
        return self

    @property
    def figures(self) -> int:
        return self.trial.distractors + 1

    def content(self) -> dict:
        """The protocol's settings (without path and hash), as plain data."""
        return self.model_dump(exclude={"path", "sha256"})


_TYPE_TAGS = {"int", "float", "str", "bool", "none", "list[str]", "list"}


def _field_path(loc: tuple) -> str:
    """The dotted key of an error, without pydantic's union-member tags (e.g. 'int', 'list[str]')."""
    parts = []
    for p in loc:
        if isinstance(p, str) and (p in _TYPE_TAGS or "[" in p):
            break
        parts.append(str(p))
    return ".".join(parts) or "(top level)"


def _messages(path: Path, err: ValidationError) -> list[str]:
    """One line per key: file, dotted key, what was expected (and what was found)."""
    expected: dict[str, list[str]] = {}
    found: dict[str, str] = {}
    for e in err.errors():
        key = _field_path(e["loc"])
        if e["type"] == "extra_forbidden":
            msg = "unknown key (see protocols/README.md for the keys)"
        elif e["type"] == "missing":
            msg = "required key is missing"
        elif e["type"] == "value_error":
            msg = e["msg"].removeprefix("Value error, ")
        else:
            msg = e["msg"].replace("Input should be", "expected")
            found[key] = f" (got {e['input']!r})"
        expected.setdefault(key, [])
        if msg not in expected[key]:
            expected[key].append(msg)
    return [f"{path}: {key}: {' or '.join(msgs)}{found.get(key, '')}" for key, msgs in expected.items()]


def load_protocol(path: str | Path) -> Protocol:
    """Read and validate a protocol TOML file. Raises ProtocolError naming file, key and expectation."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ProtocolError(f"{path}: cannot read protocol: {err.strerror or err}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ProtocolError(f"{path}: not valid TOML: {err}") from None
    try:
        proto = Protocol.model_validate(data)
    except ValidationError as err:
        raise ProtocolError("\n".join(_messages(path, err))) from None
    digest = hashlib.sha256(raw).hexdigest()
    return proto.model_copy(update={"path": str(path), "sha256": digest})


def protocol_hash(proto: Protocol) -> str:
    """SHA-256 of the protocol's validated settings (independent of comments and formatting)."""
    return hashlib.sha256(json.dumps(proto.content(), sort_keys=True).encode()).hexdigest()


def space_settings(protocol: Protocol) -> dict:
    """The GaitSpace parameters a protocol's [stimuli] asks for."""
    spec = protocol.stimuli
    return dict(n_components=spec.components, pose=spec.pose, timing=spec.timing, on_error="skip",
                feet=tuple(spec.feet) if spec.feet else None, joint_map=spec.joint_map, unit=spec.unit, up=spec.up)
