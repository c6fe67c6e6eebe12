"""The session loop: instructions, trials (fixation, target alone, search), breaks, the end.

Every finished trial is written (flushed and fsynced) before the next one starts. Escape asks for
confirmation: Y ends the session cleanly, N goes on, restarting the trial that was interrupted.

Timing. Where the display's swaps wait for its vertical blank (Display.vsync: they came at the
monitor's own rate when measured), every hold is a whole number of frames and the figures' animation
time is frames counted times the refresh period, as PsychoPy does: a hold can neither gain nor lose
a frame to clock jitter. Without vsync (Xvfb, offscreen) holds and animation follow the clock. Each
row's `frame_timing` says which.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .design import TrialSpec
from .figures import FigureBank
from .inputs import now
from .layout import Layout
from .render import Renderer, box_segments, cross_segments
from .schema import trial_row
from .text import STRINGS, render_text


class Aborted(Exception):
    """The participant or experimenter ended the session (Escape, then Y)."""


class _Restart(Exception):
    """Escape then N: run the interrupted trial again."""


@dataclass
class Session:
    protocol: object
    display: object
    inputs: object
    layout: Layout
    figures: FigureBank
    subject: str
    session: str
    speed: float = 1.0
    autopilot: object = None
    screenshots: Path | None = None
    on_trial: object = None  # called with each finished row
    simulated: bool = False
    intervals: list[float] = field(default_factory=list)

    def __post_init__(self):
        self.renderer = Renderer(self.display.ctx, self.display.size)
        d = self.protocol.display
        self.bg = d.background
        self.box_rgba = tuple(0.35 * np.array(d.figure_colour) + 0.65 * np.array(d.background)) + (1.0,)
        self.lang = d.language
        self.text_px = max(14, int(round(0.6 * self.layout.ppd * self.layout.scale)))
        self._last = None
        self._texts: dict[str, np.ndarray] = {}
        self.frame_timing = "frames" if self.display.vsync else "clock"

    # ------------------------------------------------------------------ frames
    def _frame(self, segments: list[np.ndarray], text: str | None = None) -> float:
        self.renderer.clear(self.bg)
        if segments:
            self.renderer.segments(np.concatenate(segments))
        if text is not None:
            self.renderer.image(text, self._text(text), self.layout.middle)
        t = self.display.flip()
        if self._last is not None:
            self.intervals.append(t - self._last)
        self._last = t
        self.display.poll()
        if self.autopilot is not None:
            self.autopilot.tick()
        return t

    def _text(self, key: str) -> np.ndarray:
        if key not in self._texts:
            self._texts[key] = render_text(STRINGS[self.lang].get(key, key), self.lang, self.text_px,
                                           self.protocol.display.figure_colour)
        return self._texts[key]

    def _keys(self) -> list[str]:
        out = []
        while self.inputs.keys:
            out.append(self.inputs.keys.popleft()[0])
        return out

    def _check_escape(self, keys: list[str]) -> None:
        if "escape" not in keys:
            return
        self.inputs.discard_clicks()
        while True:
            self._frame([], "confirm_quit")
            keys = self._keys()
            if "y" in keys:
                raise Aborted()
            if "n" in keys:
                raise _Restart()

    def wait_screen(self, key: str, auto_delay: float = 0.4, timeout: float | None = None) -> None:
        """Show a text screen until SPACE (or `timeout` seconds)."""
        if self.autopilot is not None:
            self.autopilot.press("space", auto_delay)
        start = now()
        while True:
            self._frame([], key)
            keys = self._keys()
            try:
                self._check_escape(keys)
            except _Restart:
                continue
            if "space" in keys or (timeout is not None and now() - start >= timeout):
                return

    # ------------------------------------------------------------------ a trial
    def _hold(self, seconds: float, draw) -> None:
        """Show draw(elapsed seconds) for `seconds` of the protocol (divided by speed)."""
        if self.frame_timing == "frames":
            for k in range(max(1, int(round(seconds / self.speed / self.display.period)))):
                self._frame(draw(k * self.display.period))
                self._check_escape(self._keys())
            return
        start = now()
        while True:
            t = self._frame(draw(now() - start))
            self._check_escape(self._keys())
            if t - start >= seconds / self.speed:
                return

    def run_trial(self, spec: TrialSpec) -> dict:
        while True:
            try:
                return self._trial(spec)
            except _Restart:
                continue

    def _trial(self, spec: TrialSpec) -> dict:
        tr = self.protocol.trial
        d = self.protocol.display
        cross = cross_segments(self.layout.middle, 0.4 * self.layout.ppd * self.layout.scale,
                               max(2.0, 0.08 * self.layout.ppd * self.layout.scale), tuple(d.figure_colour) + (1.0,))
        first = len(self.intervals)
        self._hold(tr.fixation_s, lambda t: [cross])
        alone = (spec.target, None)
        self._hold(tr.target_s, lambda t: [self.figures.segments([(alone, self.layout.middle, t, spec.target_phase)])])
        self._hold(tr.blank_s, lambda t: [])
        boxes = box_segments(self.layout.centres, self.layout.cell, 2.0, self.box_rgba) if d.boxes else np.zeros((0, 9), "f4")
        keys = [(w, spec.m if w == spec.target else 0.0) for w in spec.positions]

        def search(t):
            return [boxes, self.figures.segments([(k, c, t, ph) for k, c, ph in zip(keys, self.layout.centres, spec.phases)])]

        self.inputs.discard_clicks()
        if self.screenshots is not None:
            self.renderer.clear(self.bg)
            self.renderer.segments(np.concatenate(search(0.0)))
            shot = self.renderer.read()
        onset = self._frame(search(0.0))
        if self.screenshots is not None:
            from PIL import Image
            self.screenshots.mkdir(parents=True, exist_ok=True)
            Image.fromarray(shot).save(self.screenshots / f"trial-{spec.trial:03d}-search.png")
        if self.autopilot is not None:
            self.autopilot.search(spec, self.layout, onset)
        clicks, rt, timed_out, clock = [], None, False, self.inputs.clock
        frames = 0
        while rt is None:
            frames += 1
            t = self._frame(search(frames * self.display.period if self.frame_timing == "frames" else now() - onset))
            self._check_escape(self._keys())
            for c in self.inputs.take_clicks():
                if rt is not None:
                    break
                if c.t < onset:
                    continue  # a click from before the search display: not an answer
                pos = self.layout.hit(c.x, c.y)
                clicks.append([c.t - onset, pos])  # seconds; stored rounded, in the protocol's time
                clock = c.clock
                if pos == spec.target_position or (tr.response == "single_choice" and pos is not None):
                    rt = c.t - onset
            if rt is None and tr.search_timeout_s > 0 and t - onset >= tr.search_timeout_s / self.speed:
                timed_out = True
                break
        answered = [c for c in clicks if c[1] is not None]
        if tr.feedback and answered:
            ok = answered[0][1] == spec.target_position
            self._hold(tr.feedback_s, lambda t: [boxes, box_segments(self.layout.centres[[answered[0][1]]], self.layout.cell,
                                                                    4.0, (0.1, 0.8, 0.2, 1.0) if ok else (0.9, 0.15, 0.1, 1.0))])
        intervals = np.array(self.intervals[first:])
        limit = 1.5 * self.display.period
        row = trial_row(spec, rt=rt, correct=bool(answered) and answered[0][1] == spec.target_position and (
                            tr.response == "until_correct" or rt is not None),
                        clicks=clicks, onset_time=onset, speed=self.speed, dropped_frames=int(np.sum(intervals > limit)),
                        max_frame_interval_ms=float(1e3 * intervals.max()) if intervals.size else 0.0,
                        timed_out=timed_out, click_clock=clock, frame_timing=self.frame_timing,
                        simulated=self.simulated)
        if self.on_trial is not None:
            self.on_trial(row)
        try:
            self._hold(tr.iti_s, lambda t: [])
        except _Restart:
            pass  # the trial is on disk: Escape then N in the pause after it goes on to the next trial
        return row
