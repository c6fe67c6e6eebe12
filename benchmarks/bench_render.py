"""Per-frame cost of the render loop with 6 figures at 1920x1080, offscreen (EGL).

Run: python benchmarks/bench_render.py [--frames 1200]
Prints, per frame, the CPU time of our code (figure positions for the frame, segment array, buffer
upload, draw calls), median and 99th percentile; and separately the time until the renderer has
finished (glFinish): with Mesa's llvmpipe the "GPU" is the CPU, so that part is software
rasterisation, which a real GPU does in hardware.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from experiment.display import open_display
from experiment.figure_bank import FigureBank
from experiment.gl_renderer import Renderer, box_segments
from experiment.layout import make_layout
from stimuli import build_set, load_protocol, walks_from_dataset

ap = argparse.ArgumentParser()
ap.add_argument("--frames", type=int, default=1200)
args = ap.parse_args()

protocol = load_protocol("protocols/paper.toml")
stim, _ = build_set(protocol, walks_from_dataset("demo", protocol), "stimulus-sets/paper-demo", progress=False)
display = open_display("offscreen", size=(1920, 1080), display_rate=1000.0)
layout = make_layout(protocol.display, protocol.monitor, 6, display.size, screen_width_px=1920)
walkers = stim.walkers[:6]
keys = {(w, 0.0) for w in walkers}
d = protocol.display
bank = FigureBank(stim, keys, d.view_azimuth_deg, layout.figure_px, bone_px=d.bone_width_deg * layout.ppd,
                  joint_px=d.joint_size_deg * layout.ppd, colour=d.figure_colour)
renderer = Renderer(display.ctx, display.size)
boxes = box_segments(layout.centres, layout.cell, 2.0, (0.7, 0.7, 0.7, 1.0))
phases = np.random.default_rng(0).random(6)
cpu, wall_ours, wall_total = [], [], []
start = time.perf_counter()
for k in range(args.frames + 60):
    t0, c0 = time.perf_counter(), time.process_time()
    segs = bank.segments([((w, 0.0), c, t0 - start, ph) for w, c, ph in zip(walkers, layout.centres, phases)])
    renderer.clear(d.background)
    renderer.segments(np.concatenate([boxes, segs]))
    t1, c1 = time.perf_counter(), time.process_time()
    display.ctx.finish()
    t2 = time.perf_counter()
    if k >= 60:  # warm-up frames left out
        cpu.append((c1 - c0) * 1e3)
        wall_ours.append((t1 - t0) * 1e3)
        wall_total.append((t2 - t0) * 1e3)
n_segments = len(boxes) + len(segs)
print(f"{args.frames} frames, 6 figures, {n_segments} segments per frame, 1920x1080, {display.renderer_name}")
for label, xs in (("our CPU time per frame (process time)", cpu), ("our wall time per frame", wall_ours),
                  ("wall time incl. software rasterisation (glFinish)", wall_total)):
    xs = np.array(xs)
    print(f"{label:50s} median {np.median(xs):.3f} ms, 99th percentile {np.percentile(xs, 99):.3f} ms")
