"""Reaction-time measurement error: clicks injected through XTest at known times.

Run under an X server (Xvfb is fine): DISPLAY=:99 python benchmarks/bench_click_timing.py [--clicks 300] [--rounds 5]
A window runs the experiment's frame loop at 60 Hz while a separate process injects left clicks
with python-xlib's XTest at random moments, reading the clock (time.perf_counter, CLOCK_MONOTONIC,
the same clock in every process) just before each; a separate process, so that the true times are
not delayed by the frame loop holding Python's interpreter lock. For every click the session's timestamp (what
run_session logs) minus the true time is the measurement error; with the same clicks, the time at which glfw delivered
the event to the frame loop is what a once-per-frame poll (like PsychoPy Builder's mouse) would have logged.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np
from common import emit, spread, table

from experiment.display import open_display
from experiment.inputs import Inputs

ap = argparse.ArgumentParser()
ap.add_argument("--clicks", type=int, default=300)
ap.add_argument("--rounds", type=int, default=5, help="the clicks in this many consecutive blocks")
ap.add_argument("--size", default="320x240", help="window size; under Xvfb every frame is copied into the X server")
args = ap.parse_args()

disp = open_display("windowed", size=tuple(int(v) for v in args.size.split("x")), display_rate=60.0)
inputs = Inputs(disp)
if inputs.raw is None:
    raise SystemExit("no XInput2 raw events on this display")
ox, oy = disp.window_origin()
w, h = disp.size
# every click at its own pixel, so logged and true clicks pair by identity (position), never by index
spots = [(8 + 6 * (k % ((w - 16) // 6)), 8 + 6 * (k // ((w - 16) // 6))) for k in range(args.clicks)]
if max(y for _, y in spots) >= h - 8:
    raise SystemExit(f"{args.clicks} clicks do not fit at distinct pixels in a {w}x{h} window")
INJECTOR = r"""
import sys, time
import numpy as np
from Xlib import X, display as xdisplay
from Xlib.ext import xtest
ox, oy = int(sys.argv[1]), int(sys.argv[2])
spots = [tuple(int(v) for v in s.split(",")) for s in sys.argv[3:]]
x = xdisplay.Display()
root = x.screen().root
rng = np.random.default_rng(1)
time.sleep(0.5)
out = []
for sx, sy in spots:
    root.warp_pointer(ox + sx, oy + sy)
    x.sync()
    time.sleep(0.05 + 0.05 * rng.random())  # random phase relative to the frames
    t = time.perf_counter()
    xtest.fake_input(x, X.ButtonPress, 1)
    x.sync()  # a round trip: returns once the server has processed the press
    out.append((sx, sy, t, time.perf_counter()))
    xtest.fake_input(x, X.ButtonRelease, 1)
    x.sync()
    # glfw reads the pointer position when the frame loop handles the press (up to a frame later):
    # stay on this pixel until then
    time.sleep(0.04)
print(" ".join(f"{a},{b},{c!r},{d!r}" for a, b, c, d in out))
"""
injector = subprocess.Popen([sys.executable, "-c", INJECTOR, str(ox), str(oy)] + [f"{a},{b}" for a, b in spots],
                            stdout=subprocess.PIPE, text=True)
polled: dict[tuple[int, int], float] = {}
orig = inputs._on_button


def on_button(window, button, action, mods):
    if action == 1 and button == 0:
        t = time.perf_counter()
        x, y = glfw.get_cursor_pos(window)
        polled[(int(round(x)), int(round(y)))] = t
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
truth = [v.split(",") for v in injector.stdout.read().split()]
inputs.close()
disp.close()
logged = {(int(round(c.x)), int(round(c.y))): c for c in clicks}
rows = []  # (true time, round trip ms, our error ms, poll error ms, clock)
for sx, sy, t, after in truth:
    key = (int(sx), int(sy))
    if key in logged and key in polled:
        c = logged[key]
        rows.append((float(t), (float(after) - float(t)) * 1e3, (c.t - float(t)) * 1e3, (polled[key] - float(t)) * 1e3,
                     c.clock))
lost = len(truth) - len(rows)
data = np.array([r[:4] for r in rows])
round_trip, err, poll = data[:, 1], data[:, 2], data[:, 3]
keep = round_trip <= 1.0
blocks = np.array_split(np.arange(len(rows)), args.rounds)


def per_round(values, mask):
    return [float(np.std(values[b][mask[b]], ddof=1)) for b in blocks if mask[b].sum() > 1]


def row(label, e, mask):
    sds = per_round(e, mask)
    return [label, int(mask.sum()), f"{e[mask].mean():+.3f}", f"{np.std(e[mask], ddof=1):.3f}", spread(sds),
            f"{np.median(e[mask]):+.3f}", f"{np.percentile(e[mask], 99):+.3f}",
            f"[{e[mask].min():+.2f}, {e[mask].max():+.2f}]"]


every = np.ones(len(rows), bool)
table_rows = [row("run_session timestamps, all clicks", err, every),
              row("run_session timestamps, server round trip <= 1 ms", err, keep),
              row("once-per-frame poll, all clicks", poll, every),
              row("once-per-frame poll, server round trip <= 1 ms", poll, keep)]
print(f"{len(truth)} clicks injected, {len(rows)} paired by position, {lost} lost; "
      f"{sum(r[4] == 'x-server' for r in rows)} stamped from X server event times")
lines = [f"`DISPLAY=:99 python benchmarks/bench_click_timing.py --clicks {args.clicks} --rounds "
         f"{args.rounds}` under Xvfb: "
         f"{len(truth)} XTest clicks at random moments, each at its own pixel so that every logged click is paired "
         f"with its true click by position ({len(rows)} paired, {lost} lost), error = logged minus true time in ms. "
         f"The per-round SD is over {args.rounds} consecutive blocks of clicks: median (range). The filtered rows "
         f"keep the clicks that the X server processed within 1 ms of the true time ({int(keep.sum())} of "
         f"{len(rows)}); "
         "the others waited in a busy Xvfb before it stamped them, which no software after the server can see.", "",
         table(["clock", "clicks", "mean", "SD", "SD per round", "median", "99th pct", "range"], table_rows), "",
         f"Ratio of SDs over all clicks, poll / run_session: {np.std(poll, ddof=1) / np.std(err, ddof=1):.1f}x; "
         f"over the filtered clicks: {np.std(poll[keep], ddof=1) / np.std(err[keep], ddof=1):.1f}x."]
emit("click_timing", "\n".join(lines))
