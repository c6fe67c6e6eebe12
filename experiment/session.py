"""The session loop: experiment/task.py's sequence and trial phases, executed with moderngl.

Every finished trial is written (flushed and fsynced) at the task's commit, before anything else is
shown. Escape asks for confirmation: Y ends the session, N goes on (before the commit: the trial
again from its fixation, the row counting the interruption; after it: the next trial).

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

from core.provenance import stamp
from core.trial_schema import trial_row

from .design import TrialSpec
from .figure_bank import FigureBank
from .gl_renderer import Renderer, box_segments, cross_segments
from .inputs import now
from .layout import Layout
from .look import LOOK
from .task import COMMIT, DISPLAY_CHANGED, ESCAPE, KEYS, PHASES, SEQUENCE, between, click_mark, strings
from .text import render_text


class Aborted(Exception):
    """The participant or experimenter ended the session (Escape, then Y)."""


class _GoOn(Exception):
    """Escape then N: before the commit the trial is shown again, after it the next one starts."""


class _Disturbed(_GoOn):
    """The window changed during a trial (kinds: what changed); it goes on as after Escape then N."""

    def __init__(self, kinds: list[str]):
        super().__init__(", ".join(kinds))
        self.kinds = kinds


@dataclass
class _Search:
    """What the search phase leaves for the feedback phase and the row."""

    clicks: list = field(default_factory=list)
    rt: float | None = None
    timed_out: bool = False
    clock: str = ""
    onset: float = 0.0
    elapsed: float = 0.0       # seconds of animation shown when the search ended
    marks: list = field(default_factory=list)  # (position, kind, shown until: session clock s or None)


@dataclass
class Session:
    """driver: an Autopilot or a Script (called at every phase), or None for a person."""

    protocol: object
    display: object
    inputs: object
    layout: Layout
    figures: FigureBank
    speed: float = 1.0
    driver: object = None
    screenshots: Path | None = None
    on_trial: object = None  # called with each finished row, at the commit
    simulated: bool = False
    intervals: list[float] = field(default_factory=list)
    on_display_change: object = None  # called with each change of the window during a trial (a Runs entry)
    levels: object = None  # an adaptive session's design.LevelChooser: each level chosen as its trial starts

    def __post_init__(self):
        self.renderer = Renderer(self.display.ctx, self.display.size)
        d = self.protocol.display
        self.bg = d.background
        share = LOOK["box_figure_share"]
        self.box_rgba = tuple(share * np.array(d.figure_colour) + (1 - share) * np.array(d.background)) + (1.0,)
        self.lang = d.language
        self.px = self.layout.ppd * self.layout.scale  # pixels per degree as drawn
        self.text_px = max(LOOK["text_min_px"], int(round(LOOK["text_deg"] * self.px)))
        self.strings = strings(self.protocol)
        self._last = None
        self.in_progress: int | None = None  # the trial shown and not yet committed
        self._phase_now: str | None = None  # the trial phase being shown
        self._texts: dict[tuple, np.ndarray] = {}
        self.frame_timing = "frames" if self.display.vsync else "clock"

    # ------------------------------------------------------------------ frames
    def _frame(self, segments: list[np.ndarray], texts=()) -> float:
        """Draw one frame: segments, then texts as (key, colour, centre); returns its flip time."""
        self.renderer.clear(self.bg)
        if segments:
            self.renderer.segments(np.concatenate(segments))
        for key, colour, centre in texts:
            self.renderer.image(f"{key}|{colour}", self._text(key, colour), centre)
        t = self.display.flip()
        if self._last is not None:
            self.intervals.append(t - self._last)
        self._last = t
        self.display.poll()
        if self.driver is not None:
            self.driver.tick()
        return t

    def _text(self, key: str, colour) -> np.ndarray:
        if (key, colour) not in self._texts:
            self._texts[key, colour] = render_text(self.strings.get(key, key), self.lang, self.text_px, colour,
                                                   line_spacing=LOOK["line_spacing"])
        return self._texts[key, colour]

    def _screen_text(self, key: str):
        return [(key, tuple(self.protocol.display.figure_colour), self.layout.middle)]

    def _keys(self) -> list[str]:
        out = []
        while self.inputs.keys:
            out.append(self.inputs.keys.popleft()[0])
        return out

    def _phase(self, name: str, spec: TrialSpec | None, t: float) -> None:
        if self.driver is not None:
            self.driver.phase(name, spec, self.layout, t)

    def _check_escape(self, keys: list[str]) -> None:
        if ESCAPE["key"] not in keys:
            return
        self.inputs.discard_clicks()
        self._phase("confirm", None, now())
        while True:
            self._frame([], self._screen_text(ESCAPE["ask"]))
            keys = self._keys()
            if ESCAPE["yes"] in keys:
                raise Aborted()
            if ESCAPE["no"] in keys:
                raise _GoOn()

    def _check_display(self, spec: TrialSpec | None) -> None:
        """Where the window changed during the trial (Display.changes): the task's message until it is
        as it opened, then its go-on screen until SPACE; the change goes to on_display_change; raises
        _Disturbed, so the trial is shown again (before its commit) as after Escape then N."""
        kinds = self.display.changes()
        if not kinds:
            return
        self.inputs.discard_clicks()
        if self.on_display_change is not None:
            self.on_display_change({"Trial": spec and spec.trial, "Kinds": kinds, "Phase": self._phase_now,
                                    "WindowPx": self.display.window_size(), "At": stamp()})
        self._phase("display_changed", spec, now())
        back = False
        while True:
            if not back and self.display.as_opened():
                back = True
                self._keys()
                self._phase(f"screen:{DISPLAY_CHANGED['back']}", None, now())
            self._frame([], self._screen_text(DISPLAY_CHANGED["back" if back else "restore"]))
            keys = self._keys()
            if back and not self.display.as_opened():
                back = False
            elif back and KEYS["go_on"] in keys:
                self.inputs.discard_clicks()
                raise _Disturbed(kinds)

    def wait_screen(self, key: str, timeout: float | None = None) -> None:
        """Show a text screen until SPACE (or `timeout` seconds)."""
        start = now()
        self._phase(f"screen:{key}", None, start)
        while True:
            self._frame([], self._screen_text(key))
            keys = self._keys()
            try:
                self._check_escape(keys)
            except _GoOn:
                continue
            if KEYS["go_on"] in keys or (timeout is not None and now() - start >= timeout):
                return

    def run(self, trials: list[TrialSpec], resumed: bool = False, shown_before: int = 0) -> None:
        """The task's sequence over the trials still to do: first (or resumed) screen, the trials
        with the screens between them, the last screen. shown_before: how many earlier runs began the
        first of them and ended before its commit (its row's interruptions start there)."""
        seq = SEQUENCE
        if trials:
            self.wait_screen(seq["resumed" if resumed else "first"])
        for k, spec in enumerate(trials):
            self.run_trial(spec if self.levels is None else self.levels.spec(spec), shown_before if k == 0 else 0)
            screen = between(spec, trials[k + 1]) if k + 1 < len(trials) else None
            if screen:
                self.wait_screen(screen)
        self.wait_screen(seq["last"], timeout=seq["last_timeout_s"] / self.speed)

    # ------------------------------------------------------------------ a trial
    def _hold(self, seconds: float, draw, spec: TrialSpec | None = None) -> None:
        """Show draw(elapsed seconds) -> (segments, texts) for `seconds` of the protocol (divided by speed)."""
        if self.frame_timing == "frames":
            for k in range(max(1, int(round(seconds / self.speed / self.display.period)))):
                self._frame(*draw(k * self.display.period))
                self._check_escape(self._keys())
                self._check_display(spec)
            return
        start = now()
        while True:
            t = self._frame(*draw(now() - start))
            self._check_escape(self._keys())
            self._check_display(spec)
            if t - start >= seconds / self.speed:
                return

    def run_trial(self, spec: TrialSpec, interruptions: int = 0) -> dict | None:
        """Run one trial; its row (committed), or None where Escape then N came after the commit.
        While it runs before its commit, `in_progress` names it (a run ended then says so). A window
        changed during it (resized, iconified) pauses it until the window is back; before the commit
        it is then shown again, its row saying what disturbed it (disturbances)."""
        self.in_progress = spec.trial
        disturbances: list[str] = []
        self.display.changes()  # a change between trials is over: the trial starts on the window as it is
        while True:
            try:
                return self._trial(spec, interruptions, disturbances)
            except _Disturbed as err:
                interruptions += 1
                disturbances += err.kinds
            except _GoOn:
                interruptions += 1

    def _marks(self, marks, now_t: float):
        """Segments and texts of the marks still shown at `now_t`."""
        shown = [(p, kind) for p, kind, until in marks if until is None or now_t < until]
        if not shown:
            return [], []
        colours = LOOK["colours"]
        segs, texts = [], []
        for p, kind in shown:
            segs.append(box_segments(self.layout.centres[[p]], self.layout.cell, LOOK["mark_line_px"],
                                     tuple(colours[kind]) + (1.0,)))
            if kind not in self.strings:
                continue  # a mark without a word
            x, y = self.layout.centres[p]
            texts.append((kind, tuple(colours[kind]), (x,
                                                       y + self.layout.cell[1] / 2 - LOOK["word_gap"] * self.text_px)))
        return segs, texts

    def _trial(self, spec: TrialSpec, interruptions: int, disturbances: list[str]) -> dict | None:
        tr = self.protocol.trial
        d = self.protocol.display
        colour = tuple(d.figure_colour) + (1.0,)
        cross = cross_segments(self.layout.middle, LOOK["cross_arm_deg"] * self.px,
                               max(LOOK["cross_line_min_px"], LOOK["cross_line_deg"] * self.px), colour)
        boxes = box_segments(self.layout.centres, self.layout.cell, LOOK["box_line_px"], self.box_rgba) \
            if d.boxes else np.zeros((0, 9), "f4")
        keys = [(w, spec.m if w == spec.target else 0.0) for w in spec.positions]
        alone = (spec.target, None)

        def search_segments(t):
            return [boxes, self.figures.segments([(k, c, t, ph) for k, c, ph in zip(keys, self.layout.centres,
                                                                                     spec.phases)])]
        draws = {
            "cross": lambda t: ([cross], ()),
            "target": lambda t: ([self.figures.segments([(alone, self.layout.middle, t, spec.target_phase)])], ()),
            "nothing": lambda t: ([], ()),
        }
        first = len(self.intervals)
        found = None
        row = None
        for phase in PHASES:
            if "when" in phase and not getattr(tr, phase["when"]):
                continue
            self._phase_now = phase["name"]
            try:
                if phase["name"] == "search":
                    found = self._search(spec, search_segments)
                else:
                    if phase["draw"] == "search":  # the feedback: the figures walk on, the answer marked
                        def draw(t, s=found):
                            segs, texts = self._marks(s.marks, now())
                            return search_segments(s.elapsed + t) + segs, texts
                    else:
                        draw = draws[phase["draw"]]
                    self._phase(phase["name"], spec, now())
                    self._hold(getattr(tr, phase["hold"]), draw, spec)
            except _GoOn:
                if row is None:
                    raise
                return row  # after the commit: on to the next trial
            if phase["name"] == COMMIT:
                row = self._commit(spec, found, first, interruptions, disturbances=disturbances)
        return row

    def _search(self, spec: TrialSpec, search_segments) -> _Search:
        tr = self.protocol.trial
        s = _Search(clock=self.inputs.clock)
        self.inputs.discard_clicks()
        if self.screenshots is not None:
            self.renderer.clear(self.bg)
            self.renderer.segments(np.concatenate(search_segments(0.0)))
            shot = self.renderer.read()
        s.onset = onset = self._frame(search_segments(0.0))
        if self.screenshots is not None:
            from PIL import Image
            self.screenshots.mkdir(parents=True, exist_ok=True)
            Image.fromarray(shot).save(self.screenshots / f"trial-{spec.trial:03d}-search.png")
        self._phase("search", spec, onset)
        mark = click_mark(tr)
        frames = 0
        while s.rt is None:
            frames += 1
            s.elapsed = frames * self.display.period if self.frame_timing == "frames" else now() - onset
            segs, texts = self._marks(s.marks, now())
            t = self._frame(search_segments(s.elapsed) + segs, texts)
            self._check_escape(self._keys())
            self._check_display(spec)
            for c in self.inputs.take_clicks():
                if s.rt is not None:
                    break
                if c.t < onset:
                    continue  # a click from before the search display: not an answer
                pos = self.layout.hit(c.x, c.y)
                s.clicks.append([c.t - onset, pos])  # seconds; stored rounded, in the protocol's time
                s.clock = c.clock
                if pos == spec.target_position or (tr.response == "single_choice" and pos is not None):
                    s.rt = c.t - onset
                elif pos is not None and mark is not None:
                    s.marks.append((pos, mark["kind"], c.t + mark["s"] / self.speed))
            if s.rt is None and tr.search_timeout_s > 0 and t - onset >= tr.search_timeout_s / self.speed:
                s.timed_out = True
                break
        answer = s.clicks[-1][1] if s.rt is not None else None
        s.marks = [(answer, "right" if answer == spec.target_position else "wrong", None)] if answer is not None \
            else [(spec.target_position, "reveal", None)]
        return s

    def _commit(self, spec: TrialSpec, s: _Search, first: int, interruptions: int, *, disturbances: list[str]) -> dict:
        tr = self.protocol.trial
        answered = [c for c in s.clicks if c[1] is not None]
        intervals = np.array(self.intervals[first:])
        limit = LOOK["dropped_frame_periods"] * self.display.period
        row = trial_row(spec, rt=s.rt, correct=bool(answered) and answered[0][1] == spec.target_position and (
                            tr.response == "until_correct" or s.rt is not None),
                        clicks=s.clicks, onset_time=s.onset, speed=self.speed,
                        dropped_frames=int(np.sum(intervals > limit)),
                        max_frame_interval_ms=float(1e3 * intervals.max()) if intervals.size else 0.0,
                        timed_out=s.timed_out, click_clock=s.clock, frame_timing=self.frame_timing,
                        simulated=self.simulated, interruptions=interruptions, disturbances=tuple(disturbances))
        if self.on_trial is not None:
            self.on_trial(row)
        if self.levels is not None:
            self.levels.add(row)
        self.in_progress = None  # on disk: a run ended from here on did not interrupt it
        return row
