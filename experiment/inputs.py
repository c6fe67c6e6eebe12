"""Mouse clicks and keys, timestamped as close to the input event as the platform allows.

On X11 a second connection to the X server listens to XInput2 raw button presses on the root
window in a background thread. Each raw event carries the X server's timestamp, taken when the
server read the event from the device (or from XTest), in whole milliseconds of CLOCK_MONOTONIC,
the clock the session uses. A click's time is estimated as the middle of the interval it must lie
in: from the server's millisecond to the earlier of the next millisecond and the moment the thread
received the event. The remaining error is the server's truncation to 1 ms (at most 0.5 ms either
way, SD about 0.29 ms), independent of the frame rate; kernel and USB latency before the server
sees the event are not included. glfw, called once a frame, supplies where the click was; each
glfw click is paired with the raw press the server stamped after the previous click was delivered
and before this one was (waiting up to 50 ms for the listener thread to catch up). Where there is no X11 connection (an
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
    clock: str  # 'x-server', 'receipt', 'poll' or 'scheduled' (the offscreen autopilot's own click times)


class RawButtonClock:
    """Background listener for XInput2 raw button presses, each timed on the session clock."""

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
        self.presses: deque[tuple[float, str]] = deque()  # (time, clock) of each unused press
        self._lock = threading.Lock()
        self._stop = False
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
                press = self.press_time(ev.data.time, received)
                with self._lock:
                    self.presses.append(press)

    WRAP_MS = 2 ** 32  # the X server's timestamps are a 32-bit count of milliseconds

    @classmethod
    def press_time(cls, server_ms: int, received: float) -> tuple[float, str]:
        """(estimated time in seconds on the session clock, clock label) of one raw press.

        The server's counter wraps after 2**32 ms (49.7 days of uptime); it is unwrapped to the
        period that puts it nearest the receipt time. When even the unwrapped time is not on the
        session's clock (received before it, or over a second after), the receipt time is used
        and labelled 'receipt'.
        """
        lag_ms = received * 1000.0 - server_ms
        server = (server_ms + round(lag_ms / cls.WRAP_MS) * cls.WRAP_MS) / 1000.0
        if not -0.002 <= received - server <= 1.0:
            return received, "receipt"
        return (server + min(server + 0.001, received)) / 2, "x-server"

    RECEIPT_SLACK = 0.05  # s: a press timed by its receipt may be received after glfw delivered it

    def match(self, after: float, before: float) -> tuple[float, str] | None:
        """(estimated time, clock) of the earliest unused press timed in (after, before]; that press
        is used up, and so is any older one. None when there is none (yet).

        The earliest, one at a time: two clicks handled in the same frame each get their own press.
        A press timed by its receipt ('receipt' clock) may lie up to RECEIPT_SLACK after `before`,
        since the listener thread can receive it after glfw has delivered the click.
        """
        with self._lock:
            while self.presses and self.presses[0][0] <= after - 0.0005:
                self.presses.popleft()
            if not self.presses:
                return None
            t, clock = self.presses[0]
            if t > before + (self.RECEIPT_SLACK if clock == "receipt" else 0.0005):
                return None
            return self.presses.popleft()

    def close(self) -> None:
        self._stop = True
        try:
            self._d.close()
        except Exception:
            pass


class Inputs:
    """Collects clicks (window pixels, session clock) and key presses for the session loop."""

    WAIT = 0.05  # seconds a glfw click waits for its raw event before it falls back to the poll time

    def __init__(self, display):
        self._ready: deque[Click] = deque()
        self._pending: deque[tuple[float, float, float]] = deque()
        self._last_poll = 0.0
        self.keys: deque[tuple[str, float]] = deque()
        self.raw = None
        if display.window is not None and os.environ.get("DISPLAY"):
            try:
                self.raw = RawButtonClock()
            except Exception:
                self.raw = None
        if display.window is not None:
            import glfw
            self._glfw = glfw
            glfw.set_mouse_button_callback(display.window, self._on_button)
            # glfw calls back with (window, key, scancode, action, mods)
            glfw.set_key_callback(display.window, lambda _window, key, _scan, action, _mods: self._on_key(key, action))

    @property
    def clock(self) -> str:
        return "x-server" if self.raw is not None else "poll"

    def _on_button(self, window, button, action, mods) -> None:
        if action != self._glfw.PRESS or button != self._glfw.MOUSE_BUTTON_LEFT:
            return
        x, y = self._glfw.get_cursor_pos(window)
        self._pending.append((x, y, now()))

    def take_clicks(self) -> list[Click]:
        """Clicks whose times are known, oldest first."""
        while self._pending:
            x, y, t_poll = self._pending[0]
            found = self.raw.match(self._last_poll, t_poll) if self.raw is not None else None
            if found is None and self.raw is not None and now() - t_poll < self.WAIT:
                break  # the listener has not seen this press yet
            self._pending.popleft()
            self._last_poll = t_poll
            t, clock = found if found is not None else (t_poll, "poll")
            self._ready.append(Click(x, y, t, clock))
        out = list(self._ready)
        self._ready.clear()
        return out

    def discard_clicks(self) -> None:
        self.take_clicks()
        self._pending.clear()

    _KEYS = {"SPACE": "space", "ESCAPE": "escape", "Y": "y", "N": "n"}

    def _on_key(self, key: int, action: int) -> None:
        if action != self._glfw.PRESS:
            return
        for name, label in self._KEYS.items():
            if key == getattr(self._glfw, f"KEY_{name}"):
                self.keys.append((label, now()))

    def inject_click(self, x: float, y: float, t: float) -> None:
        """A click delivered directly (offscreen autopilot), at the time `t` it was made ('scheduled' clock)."""
        self._ready.append(Click(x, y, t, "scheduled"))

    def inject_key(self, key: str) -> None:
        self.keys.append((key, now()))

    def close(self) -> None:
        if self.raw is not None:
            self.raw.close()
