"""The window (glfw + moderngl) or an offscreen EGL framebuffer, with frame timing.

Frame onsets: after each buffer swap the GPU is waited for (glFinish) and the clock is read, so a
timestamp is the moment the frame is on its way to the screen, not when it was drawn. The clock is
time.perf_counter, CLOCK_MONOTONIC on Linux. Where swaps do not wait for the vertical blank (no
vsync, as under Xvfb or offscreen), frames are paced by the clock at the protocol's display rate
and the sidecar says so.
"""
from __future__ import annotations

import re
import time
import warnings
from dataclasses import dataclass, field

import moderngl
import numpy as np

from core.commands import CommandError

now = time.perf_counter


class DisplayError(CommandError, RuntimeError):
    pass


@dataclass
class Display:
    mode: str  # windowed | fullscreen | offscreen
    size: tuple[int, int]
    screen_width_px: int
    ctx: moderngl.Context
    window: object = None
    refresh_hz: float = 0.0
    mode_hz: float = 0.0  # the monitor's refresh rate as its video mode states it
    vsync: bool = False
    period: float = 1 / 60
    _next: float = 0.0
    _glfw: object = field(default=None, repr=False)
    _changes: list = field(default_factory=list, repr=False)

    def _changed(self, kind: str) -> None:
        if kind not in self._changes:
            self._changes.append(kind)

    def changes(self) -> list[str]:
        """What changed the window since the last call (glfw: 'resize', its framebuffer no longer the
        size it opened at; 'hidden', iconified), and forget them. Focus is not watched: window
        managers move it at will (on opening, on a mode switch), and keys reach only a focused window."""
        out, self._changes = self._changes, []
        return out

    def window_size(self) -> list[int]:
        """[width, height] of the window's framebuffer now (px; offscreen: the size it opened at)."""
        return list(self.size) if self.window is None else list(self._glfw.get_framebuffer_size(self.window))

    def as_opened(self) -> bool:
        """Whether the window is as it opened: shown, at its size (always, offscreen)."""
        if self.window is None:
            return True
        return not self._glfw.get_window_attrib(self.window,
                                                self._glfw.ICONIFIED) and tuple(self.window_size()) == self.size

    @property
    def renderer_name(self) -> str:
        return f"{self.ctx.info['GL_RENDERER']} / OpenGL {self.ctx.info['GL_VERSION']}"

    def flip(self) -> float:
        """Show what was drawn; returns the onset timestamp (after the swap and the GPU finishing)."""
        if self.window is not None:
            self._glfw.swap_buffers(self.window)
        self.ctx.finish()
        if not self.vsync:
            wait = self._next - now()
            if wait > 0:
                time.sleep(wait)
            t = now()
            self._next = max(self._next + self.period, t - self.period)
            return t
        return now()

    def poll(self) -> None:
        if self.window is not None:
            self._glfw.poll_events()

    def window_origin(self) -> tuple[int, int]:
        if self.window is None:
            return 0, 0
        return self._glfw.get_window_pos(self.window)

    def close(self) -> None:
        if self.window is not None:
            self._glfw.destroy_window(self.window)
            self._glfw.terminate()
            self.window = None
        else:
            self.ctx.release()


def open_display(mode: str = "fullscreen", screen: int = 0, size: tuple[int, int] = (1280, 720),
                 display_rate: float = 60.0) -> Display:
    """Open the display and measure its refresh rate (median of 60 swap intervals)."""
    if mode == "offscreen":
        ctx = moderngl.create_standalone_context(backend="egl", require=330)
        fbo = ctx.simple_framebuffer(size)
        fbo.use()
        disp = Display("offscreen", size, size[0], ctx)
    else:
        disp = _window(mode, screen, size)
    _measure_refresh(disp, display_rate)
    return disp


def _window(mode: str, screen: int, size: tuple[int, int]) -> Display:
    """A glfw window, full screen or not, on `screen`, its OpenGL 3.3 context current and swaps vsynced."""
    import glfw
    with warnings.catch_warnings(record=True) as said:  # glfw's reason, in our one line, not as a warning
        warnings.simplefilter("always")
        started = glfw.init()
    if not started:
        # pyglfw words its warnings "(code) b'description'"
        why = "; ".join(re.sub(r"^\(\d+\) b'(.*)'$", r"\1", str(w.message)) for w in said) or "no display?"
        raise DisplayError(f"cannot start glfw ({why}): set DISPLAY, or use --offscreen")
    monitors = glfw.get_monitors()
    if not 0 <= screen < len(monitors):
        glfw.terminate()
        raise DisplayError(f"--screen {screen}: there are {len(monitors)} screens (0..{len(monitors) - 1})")
    monitor = monitors[screen]
    vidmode = glfw.get_video_mode(monitor)
    for hint, value in ((glfw.CONTEXT_VERSION_MAJOR, 3), (glfw.CONTEXT_VERSION_MINOR, 3),
                        (glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE), (glfw.RESIZABLE, False),
                        (glfw.SAMPLES, 0)):
        glfw.window_hint(hint, value)
    if mode == "fullscreen":
        size = (vidmode.size.width, vidmode.size.height)
        window = glfw.create_window(*size, "gait search", monitor, None)
    else:
        window = glfw.create_window(*size, "gait search", None, None)
        if window:
            mx, my = glfw.get_monitor_pos(monitor)
            glfw.set_window_pos(window, mx, my)
    if not window:
        glfw.terminate()
        raise DisplayError("glfw could not open an OpenGL 3.3 window")
    glfw.make_context_current(window)
    glfw.swap_interval(1)
    ctx = moderngl.create_context(require=330)
    disp = Display(mode, tuple(glfw.get_framebuffer_size(window)), vidmode.size.width, ctx, window, _glfw=glfw)
    disp.mode_hz = float(vidmode.refresh_rate or 0)
    for _ in range(10):  # let the window appear and the compositor settle
        glfw.poll_events()
        glfw.swap_buffers(window)
    glfw.set_framebuffer_size_callback(window, lambda w, width, height: disp._changed("resize")
                                       if (width, height) != disp.size else None)
    glfw.set_window_iconify_callback(window, lambda w, iconified: disp._changed("hidden") if iconified else None)
    return disp


def _measure_refresh(disp: Display, display_rate: float) -> None:
    """The display's refresh: measured over 60 swaps where they wait for the vertical blank, else the
    stimuli's own rate, the frames then paced by the clock."""
    disp.period = 1.0 / display_rate
    stamps = []
    for _ in range(61):
        disp.ctx.clear(0, 0, 0)
        if disp.window is not None:
            disp._glfw.swap_buffers(disp.window)
        disp.ctx.finish()
        stamps.append(now())
    interval = float(np.median(np.diff(stamps)))
    # swaps wait for the vertical blank when they come at the monitor's own rate; slow swaps at
    # another rate (a software copy, as under Xvfb) are not a refresh
    disp.vsync = (disp.window is not None and disp.mode_hz > 0
                  and abs(1.0 / interval - disp.mode_hz) < 0.1 * disp.mode_hz)
    disp.refresh_hz = 1.0 / interval if disp.vsync else float(display_rate)
    disp.period = 1.0 / disp.refresh_hz
    disp._next = now()
