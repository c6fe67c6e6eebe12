"""A replayed input schedule: fixed keys and clicks, given to `run_session --replay FILE` and, by
online/driver.py, to the page, so that both runners meet exactly the same input (the conformance
test). It is not a participant: it clicks what the schedule names (a position, the target, or a point
outside every figure), so a session it answers is marked simulated and tests the runners, not people.

The schedule is a JSON list of steps, used in order. Each names the screen or phase it waits for
(`on`: "screen:<key>", "fixation", "target", "blank", "search", "feedback", "pause" or "confirm"),
optionally the trial (`trial`), and what happens `after_s` seconds (of the protocol: divided by
--speed) after that screen or phase began: a key (`key`: space, escape, y, n), a click (`click`: a
display position, "target", "other" (the position after the target's), "outside", or "between": the
midpoint of positions 0 and 1, between their boxes in a grid), or a picture of
the screen (`shot`: a name; saved as <name>.png in run_session's --screenshots folder, offscreen, or
the driver's, by the first frame drawn once it is due). As a screen or phase begins, every step at the head of the
list that waits for it is taken.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from core.commands import CommandError

OUTSIDE = (5.0, 5.0)  # pixels from the window's top left: outside every figure's box in every layout
KEYS = ("space", "escape", "y", "n")
PHASES = ("fixation", "target", "blank", "search", "feedback", "pause", "confirm")


class ScheduleError(CommandError, ValueError):
    """A schedule file that cannot be replayed; the message names the step and field."""


@dataclass(frozen=True)
class Action:
    at: float                          # seconds on the runner's clock
    key: str | None = None
    xy: tuple[float, float] | None = None
    pos: int | None = None             # the position clicked, None outside the figures
    shot: str | None = None


def load_schedule(path: str | Path) -> list[dict]:
    """The steps of a schedule file, checked."""
    where = str(path)
    try:
        steps = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ScheduleError(f"{where}: not a readable JSON schedule ({err})") from None
    if not isinstance(steps, list):
        raise ScheduleError(f"{where}: a schedule is a JSON list of steps")
    for k, step in enumerate(steps, 1):
        bad = None
        if not isinstance(step, dict):
            bad = "a step is an object"
        elif not (isinstance(step.get("on"), str) and (step["on"] in PHASES or step["on"].startswith("screen:"))):
            bad = f"on must be a phase ({', '.join(PHASES)}) or screen:<key>, got {step.get('on')!r}"
        elif not isinstance(step.get("after_s", 0), (int, float)) or step.get("after_s", 0) < 0:
            bad = f"after_s must be seconds >= 0, got {step.get('after_s')!r}"
        elif sum(k in step for k in ("key", "click", "shot")) != 1:
            bad = "a step has one of key, click or shot"
        elif "shot" in step and not (isinstance(step["shot"], str) and step["shot"].isidentifier()):
            bad = f"shot must be a name of letters, digits and _, got {step['shot']!r}"
        elif "key" in step and step["key"] not in KEYS:
            bad = f"key must be one of {', '.join(KEYS)}, got {step['key']!r}"
        elif "click" in step and not (step["click"] in ("target", "other", "outside", "between")
                                      or (isinstance(step["click"], int) and step["click"] >= 0)):
            bad = f"click must be a position, 'target', 'other', 'outside' or 'between', got {step['click']!r}"
        if bad:
            raise ScheduleError(f"{where}: step {k}: {bad}")
    return steps


class Schedule:
    """The steps still to come; `due` turns those a beginning screen or phase takes into actions."""

    def __init__(self, steps: list[dict], speed: float):
        self.steps = list(steps)
        self.speed = speed

    def due(self, name: str, trial: int | None, target_position: int | None, centres, *, t: float) -> list[Action]:
        out = []
        while self.steps and self.steps[0]["on"] == name and self.steps[0].get("trial", trial) == trial:
            step = self.steps.pop(0)
            at = t + step.get("after_s", 0.0) / self.speed
            if "key" in step or "shot" in step:
                out.append(Action(at, key=step.get("key"), shot=step.get("shot")))
                continue
            named = {"target": target_position, "other": (target_position + 1) % len(centres), "outside": None,
                     "between": None}
            pos = named[step["click"]] if step["click"] in named else step["click"]
            xy = (tuple((float(a) + float(b)) / 2 for a, b in zip(centres[0], centres[1]))
                  if step["click"] == "between" else
                  OUTSIDE if pos is None else tuple(float(v) for v in centres[pos]))
            out.append(Action(at, xy=xy, pos=pos))
        return out


class Replay:
    """run_session's driver for a schedule: keys and clicks handed to the session at their times;
    shots read from the offscreen framebuffer into `shots` (a folder) after the frame is drawn."""

    def __init__(self, inputs, steps: list[dict], speed: float, display=None, *, shots: Path | None = None):
        self.inputs = inputs
        self.schedule = Schedule(steps, speed)
        self.queue: list[Action] = []
        self.display, self.shots = display, shots

    def phase(self, name: str, spec, layout, t: float) -> None:
        self.queue += self.schedule.due(name, spec.trial if spec is not None else None,
                                        spec.target_position if spec is not None else None, layout.centres, t=t)

    def tick(self) -> None:
        from .inputs import now
        t = now()
        for a in sorted((a for a in self.queue if a.at <= t), key=lambda a: a.at):
            if a.shot is not None:
                self._shot(a.shot)
            elif a.key is not None:
                self.inputs.inject_key(a.key)
            else:
                self.inputs.inject_click(*a.xy, a.at)
        self.queue = [a for a in self.queue if a.at > t]

    def _shot(self, name: str) -> None:
        if self.shots is None or self.display is None or self.display.mode != "offscreen":
            return  # a window's frame cannot be read back after its swap: shots are offscreen only
        import numpy as np
        from PIL import Image
        w, h = self.display.size
        rgb = np.frombuffer(self.display.ctx.fbo.read(components=3), dtype=np.uint8).reshape(h, w, 3)[::-1]
        self.shots.mkdir(parents=True, exist_ok=True)
        Image.fromarray(rgb).save(self.shots / f"{name}.png")

    def close(self) -> None:
        pass
