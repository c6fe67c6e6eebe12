"""A scripted participant, so tests and demos run the real experiment loop end to end.

It is not a model observer (see `simulate` for those): it knows where the target is and answers
with made-up reaction times, RT = 0.7 s + 0.05 s (m - 0.82)^2 + a log-normal part (median 0.3 s),
all divided by --speed, and a first click on a wrong figure with probability 0.15. Under X11 it
moves the pointer and clicks through the XTest extension, so its clicks travel the same path as a
mouse's (X server, glfw, the raw-event clock); offscreen it hands clicks and keys to the session
directly.
"""
from __future__ import annotations

import numpy as np

from .inputs import now


class Autopilot:
    def __init__(self, display, inputs, seed: int, speed: float):
        self.display = display
        self.inputs = inputs
        self.rng = np.random.default_rng(seed)
        self.speed = speed
        self.queue: list[tuple[float, str, tuple]] = []
        self.xtest = None
        if display.window is not None:
            try:
                from Xlib import X, XK, display as xdisplay
                from Xlib.ext import xtest
                self._X, self._xtest = X, xtest
                self.xtest = xdisplay.Display()
                self._keycodes = {k: self.xtest.keysym_to_keycode(XK.string_to_keysym(s))
                                  for k, s in (("space", "space"), ("y", "y"), ("n", "n"))}
            except Exception:
                self.xtest = None

    def press(self, key: str, delay: float = 0.3) -> None:
        self.queue.append((now() + delay / self.speed, "key", (key,)))

    def search(self, spec, layout, onset: float) -> None:
        """Plan the clicks of one search display that began at `onset`."""
        rt = (0.7 + 0.05 * (spec.m - 0.82) ** 2 + float(self.rng.lognormal(np.log(0.3), 0.35))) / self.speed
        others = [p for p in range(len(layout.centres)) if p != spec.target_position]
        if self.rng.random() < 0.15:
            wrong = int(self.rng.choice(others))
            self.queue.append((onset + 0.6 * rt, "click", tuple(layout.centres[wrong])))
        self.queue.append((onset + rt, "click", tuple(layout.centres[spec.target_position])))

    def tick(self) -> None:
        t = now()
        due = [a for a in self.queue if a[0] <= t]
        self.queue = [a for a in self.queue if a[0] > t]
        for _, kind, args in sorted(due):
            if kind == "key":
                self._key(args[0])
            else:
                self._click(*args)

    def _click(self, x: float, y: float) -> None:
        if self.xtest is None:
            self.inputs.inject_click(x, y, now())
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
