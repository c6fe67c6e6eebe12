"""Mouse clicks and keys, timestamped as close to the input event as the platform allows.

On X11 a second connection to the X server listens to XInput2 raw button presses on the root
window in a background thread. Each raw event carries the X server's timestamp, taken when the
server read the event from the device (or from XTest), in whole milliseconds of CLOCK_MONOTONIC,
the clock the session uses. A click's time is estimated as the middle of the interval it must lie
in: from the server's millisecond to the earlier of the next millisecond and the moment the thread
received the event. The remaining error is the server's truncation to 1 ms (at most 0.5 ms either
way, SD about 0.29 ms), independent of the frame rate; kernel and USB latency before the server
sees the event are not included. glfw, called once a frame, supplies where the click was; each
glfw click is paired with the oldest raw press not yet used. Where there is no X11 connection (an
offscreen run, Wayland), a click's time is when glfw or the caller delivered it ('poll' clock),
which lags the event by up to a frame.
"""
from __future__ import annotations

import os
import threading
import time
from collections import deque
from dataclasses import dataclass

now = time.perf_counter


@dataclass(frozen=True)
class Click:
    x: float
    y: float
    t: float  # seconds, session clock
    clock: str  # 'x-server' or 'poll'


class RawButtonClock:
    """Background listener for XInput2 raw button presses; gives (event time, receipt time) pairs."""

    def __init__(self, display_name: str | None = None):
        from Xlib import display as xdisplay
        from Xlib.ext import xinput
        from Xlib.protocol import rq

        raw = rq.Struct(rq.Card16("deviceid"), rq.Card32("time"), rq.Card32("detail"), rq.Card16("sourceid"),
                        rq.Card16("valuators_len"), rq.Card32("flags"), rq.Pad(4))
        self._xinput = xinput
        self._d = xdisplay.Display(display_name)
        info = self._d.query_extension("XInputExtension")
        if info is None:
            raise RuntimeError("the X server has no XInput extension")
        self._d.ge_add_event_data(info.major_opcode, xinput.RawButtonPress, raw)
        self._d.screen().root.xinput_select_events([(xinput.AllMasterDevices, xinput.RawButtonPressMask)])
        self._d.flush()
        self.presses: deque[tuple[float, float]] = deque()
        self._lock = threading.Lock()
        self._stop = False
        self.offset_ms: float | None = None
        self._thread = threading.Thread(target=self._loop, name="x-raw-buttons", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop:
            try:
                ev = self._d.next_event()
            except Exception:  # the connection closed
                return
            received = now()
            if getattr(ev, "evtype", None) == self._xinput.RawButtonPress and ev.data.detail == 1:
                server = ev.data.time / 1000.0
                with self._lock:
                    self.presses.append((server, received))

    def take(self, before: float, window: float = 0.5) -> float | None:
        """The estimated time of the oldest unused press received up to `before` (dropping presses
        older than `window` seconds), or None."""
        with self._lock:
            while self.presses and self.presses[0][1] < before - window:
                self.presses.popleft()
            if not self.presses or self.presses[0][1] > before:
                return None
            server, received = self.presses.popleft()
        # the X server clock is CLOCK_MONOTONIC in ms; if it is not (received far from server), use receipt
        if not -0.002 <= received - server <= 1.0:
            return received
        upper = min(server + 0.001, received)
        return (server + upper) / 2

    def close(self) -> None:
        self._stop = True
        try:
            self._d.close()
        except Exception:
            pass


class Inputs:
    """Collects clicks (window pixels, session clock) and key presses for the session loop."""

    def __init__(self, display):
        self.clicks: deque[Click] = deque()
        self.keys: deque[tuple[str, float]] = deque()
        self.raw = None
        self._display = display
        if display.window is not None and os.environ.get("DISPLAY"):
            try:
                self.raw = RawButtonClock()
            except Exception:
                self.raw = None
        if display.window is not None:
            import glfw
            self._glfw = glfw
            glfw.set_mouse_button_callback(display.window, self._on_button)
            glfw.set_key_callback(display.window, self._on_key)

    @property
    def clock(self) -> str:
        return "x-server" if self.raw is not None else "poll"

    def _on_button(self, window, button, action, mods) -> None:
        if action != self._glfw.PRESS or button != self._glfw.MOUSE_BUTTON_LEFT:
            return
        t_poll = now()
        x, y = self._glfw.get_cursor_pos(window)
        t = self.raw.take(t_poll) if self.raw is not None else None
        self.clicks.append(Click(x, y, t if t is not None else t_poll, "x-server" if t is not None else "poll"))

    _KEYS = {"SPACE": "space", "ESCAPE": "escape", "Y": "y", "N": "n"}

    def _on_key(self, window, key, scancode, action, mods) -> None:
        if action != self._glfw.PRESS:
            return
        for name, label in self._KEYS.items():
            if key == getattr(self._glfw, f"KEY_{name}"):
                self.keys.append((label, now()))

    def inject_click(self, x: float, y: float, t: float) -> None:
        """A click delivered directly (offscreen autopilot)."""
        self.clicks.append(Click(x, y, t, "poll"))

    def inject_key(self, key: str) -> None:
        self.keys.append((key, now()))

    def close(self) -> None:
        if self.raw is not None:
            self.raw.close()
