"""The scripted participant: a model observer at the controls, so tests and demos run the real
experiment loop end to end with answers that come from the figures on the screen.

Each search display is answered by an `observers.ModelParticipant` (the same model `simulate`
uses): it scores the six figures it is shown against its memory of the target's recorded walk and
clicks them in order of score until the target (or once, in single-choice mode), at the times its
evidence model gives, divided by --speed. Nothing about the answer is written here. Under X11 it
moves the pointer and clicks through the XTest extension, so its clicks travel the same path as a
mouse's (X server, glfw, the raw-event clock); offscreen it hands clicks to the session directly,
stamped with the moment the model clicked ('scheduled' clock), so its RTs are not rounded to frames.
"""
from __future__ import annotations

import numpy as np

from .inputs import now


class Autopilot:
    """participant: an observers.ModelParticipant; seed: its random stream (recorded in the sidecar)."""

    def __init__(self, display, inputs, participant, seed: int, *, speed: float):
        self.display = display
        self.inputs = inputs
        self.participant = participant
        self.rng = np.random.default_rng(seed)
        self.speed = speed
        self.queue: list[tuple[float, str, tuple]] = []
        self.xtest = None
        if display.window is not None:
            try:
                from Xlib import XK, X
                from Xlib import display as xdisplay
                from Xlib.ext import xtest
                self._X, self._xtest = X, xtest
                self.xtest = xdisplay.Display()
                self._keycodes = {k: self.xtest.keysym_to_keycode(XK.string_to_keysym(s))
                                  for k, s in (("space", "space"), ("y", "y"), ("n", "n"))}
            except Exception:
                self.xtest = None

    SPACE_AFTER_S = 0.4  # on every text screen it presses SPACE this long after the screen appears

    def phase(self, name: str, spec, layout, t: float) -> None:
        """Called as each screen or trial phase begins at `t` (session clock)."""
        # a search's clicks belong to it: once anything else begins (its feedback, a pause for the
        # display, a screen) those not yet made are void (the page's scripted observer does the same)
        self.queue = [a for a in self.queue if a[1] != "click"]
        if name.startswith("screen:"):
            self.queue.append((t + self.SPACE_AFTER_S / self.speed, "key", ("space",)))
        elif name == "search":
            self.search(spec, layout, t)

    def search(self, spec, layout, onset: float) -> None:
        """Plan the clicks of one search display that began at `onset`: the model's answer."""
        res = self.participant.answer([spec], self.rng)
        for c in range(int(res["n_clicks"][0])):
            at = onset + float(res["click_times"][0, c]) / self.speed
            self.queue.append((at, "click", tuple(layout.centres[int(res["order"][0, c])])))

    def tick(self) -> None:
        t = now()
        due = [a for a in self.queue if a[0] <= t]
        self.queue = [a for a in self.queue if a[0] > t]
        for at, kind, args in sorted(due):
            if kind == "key":
                self._key(args[0])
            else:
                self._click(at, *args)

    def _click(self, at: float, x: float, y: float) -> None:
        if self.xtest is None:
            self.inputs.inject_click(x, y, at)
            return
        ox, oy = self.display.window_origin()
        root = self.xtest.screen().root
        root.warp_pointer(int(round(ox + x)), int(round(oy + y)))
        self._xtest.fake_input(self.xtest, self._X.ButtonPress, 1)
        self._xtest.fake_input(self.xtest, self._X.ButtonRelease, 1)
        self.xtest.flush()

    def _key(self, key: str) -> None:
        if self.xtest is None:
            self.inputs.inject_key(key)
            return
        code = self._keycodes[key]
        self._xtest.fake_input(self.xtest, self._X.KeyPress, code)
        self._xtest.fake_input(self.xtest, self._X.KeyRelease, code)
        self.xtest.flush()

    def close(self) -> None:
        if self.xtest is not None:
            self.xtest.close()
