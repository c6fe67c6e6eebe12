"""Reaction-time measurement error: clicks injected through XTest at known times.

Run under an X server (Xvfb is fine): DISPLAY=:99 python benchmarks/bench_click_timing.py [--clicks 300]
A window runs the experiment's frame loop at 60 Hz while a separate process injects left clicks
with python-xlib's XTest at random moments, reading the clock (time.perf_counter, CLOCK_MONOTONIC,
the same clock in every process) just before each; a separate process, so that the true times are
not delayed by the frame loop holding Python's interpreter lock. For every click the session's timestamp (what run_session logs) minus the true
time is the measurement error; with the same clicks, the time at which glfw delivered the event to
the frame loop is what a once-per-frame poll (like PsychoPy Builder's mouse) would have logged.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np

from experiment.display import open_display
from experiment.inputs import Inputs

ap = argparse.ArgumentParser()
ap.add_argument("--clicks", type=int, default=300)
ap.add_argument("--size", default="320x240", help="window size; under Xvfb every frame is copied into the X server")
args = ap.parse_args()

disp = open_display("windowed", size=tuple(int(v) for v in args.size.split("x")), display_rate=60.0)
inputs = Inputs(disp)
if inputs.raw is None:
    raise SystemExit("no XInput2 raw events on this display")
ox, oy = disp.window_origin()
INJECTOR = r"""
import sys, time
import numpy as np
from Xlib import X, display as xdisplay
from Xlib.ext import xtest
n, x0, y0 = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
x = xdisplay.Display()
x.screen().root.warp_pointer(x0, y0)
x.flush()
rng = np.random.default_rng(1)
time.sleep(0.5)
out = []
for _ in range(n):
    time.sleep(0.05 + 0.05 * rng.random())  # random phase relative to the frames
    t = time.perf_counter()
    xtest.fake_input(x, X.ButtonPress, 1)
    x.sync()  # a round trip: returns once the server has processed the press
    out.append((t, time.perf_counter()))
    xtest.fake_input(x, X.ButtonRelease, 1)
    x.flush()
print(" ".join(f"{a!r},{b!r}" for a, b in out))
"""
injector = subprocess.Popen([sys.executable, "-c", INJECTOR, str(args.clicks), str(ox + disp.size[0] // 2), str(oy + disp.size[1] // 2)],
                            stdout=subprocess.PIPE, text=True)
polled: list[float] = []
orig = inputs._on_button


def on_button(window, button, action, mods):
    if action == 1 and button == 0:
        polled.append(time.perf_counter())
    orig(window, button, action, mods)


import glfw  # noqa: E402
glfw.set_mouse_button_callback(disp.window, on_button)
clicks = []
while injector.poll() is None:
    disp.ctx.clear(0.5, 0.5, 0.5)
    disp.flip()
    disp.poll()
    clicks += inputs.take_clicks()
time.sleep(0.1)
clicks += inputs.take_clicks()
pairs = [tuple(float(x) for x in v.split(",")) for v in injector.stdout.read().split()]
truth = [a for a, _ in pairs]
sent = np.array([b for _, b in pairs])
inputs.close()
disp.close()
n = min(len(clicks), len(truth))
logged = np.array([c.t for c in clicks[:n]])
true = np.array(truth[:n])
err = (logged - true) * 1e3
poll = (np.array(polled[:n]) - true) * 1e3
print(f"{n} clicks ({sum(c.clock == 'x-server' for c in clicks[:n])} stamped from X server event times), "
      f"frame loop at {disp.refresh_hz:.0f} Hz")
round_trip = (sent[:n] - true) * 1e3
keep = round_trip <= 1
print(f"{np.sum(~keep)} clicks took the X server over 1 ms to process (round trip from reading the clock; "
      f"Xvfb busy, or the injector descheduled): their server timestamps are late by as much, whatever the software")
print(f"clicks the server processed within 1 ms ({keep.sum()}): run_session error mean {err[keep].mean():+.3f} ms, "
      f"SD {err[keep].std(ddof=1):.3f} ms, range [{err[keep].min():+.3f}, {err[keep].max():+.3f}] ms")
for label, e in (("run_session timestamps", err), ("once-per-frame poll", poll)):
    p50, p99 = np.percentile(e, [50, 99])
    print(f"{label:23s} error mean {e.mean():+.3f} ms, SD {e.std(ddof=1):.3f} ms, median {p50:+.3f}, "
          f"99th pct {p99:+.3f}, range [{e.min():+.3f}, {e.max():+.3f}] ms, over 1 ms: {np.sum(np.abs(e) > 1)}")
