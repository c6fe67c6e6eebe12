"""Timing of the online experiment in headless Chromium and Firefox ESR: RT error of dispatched
clicks, and frames.

Run: python benchmarks/bench_online_timing.py [--rounds 5]
(needs Chromium and Firefox ESR, playwright and websockets, and `npm ci --prefix experiment/online/web`;
builds a small timing set.)

Ours: whole sessions of the gait search page (export_online, ?autopilot=external) on a protocol
of 18 short trials; the driver waits in the page until each planned click is due and clicks the
figure with the browser's own input (Chromium: Playwright's mouse, CDP Input.dispatchMouseEvent;
Firefox: WebDriver BiDi input.performActions). A click's error is its recorded time (onset + the
row's click time: the event's timestamp) minus the moment the driver sent it (performance.now() in
the page just before dispatch).
Reference: jsPsych 8's own html-button-response plugin, 30 trials, a button clicked the same way
after a random 300-800 ms; its RT is performance.now() in the click handler minus the trial's
start, rounded to ms; error = RT - (sent - start).
Each round runs ours and the reference in each browser in turn. Frame intervals come from our rows'
recorded intervals.
"""
from __future__ import annotations

import argparse
import json
import random
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.common import emit, med, spread, table  # noqa: E402
from experiment.online.browsers import find_chromium, find_firefox  # noqa: E402
from experiment.online.driver import BROWSERS, PageRun, browser_page, run_browser_session, static_server  # noqa: E402
from experiment.online.export import JSPSYCH, WEB, export  # noqa: E402
from observers import load_params  # noqa: E402
from stimuli import build_set, load_protocol, walks_from_dataset  # noqa: E402

TIMING = (ROOT / "protocols" / "demo.toml").read_text() \
    .replace("targets = 3", "targets = 2").replace("practice_trials = 2", "practice_trials = 0") \
    .replace("fixation_s = 0.5", "fixation_s = 0.2").replace("target_s = 3.0", "target_s = 0.5") \
    .replace("blank_s = 0.3", "blank_s = 0.1").replace("iti_s = 0.7", "iti_s = 0.2")

REFERENCE = """<!DOCTYPE html><html><head><meta charset="utf-8">
<link rel="stylesheet" href="jspsych.css"><script src="jspsych.js"></script><script src="button.js"></script>
</head><body><script>
const jsPsych = jsPsychModule.initJsPsych();
window.ref = {onset: null, done: false};
const trials = Array.from({length: %d}, () => ({type: jsPsychHtmlButtonResponse, stimulus: "",
  choices: ["click"], on_load: () => { ref.onset = performance.now(); }}));
jsPsych.run(trials).then(() => { ref.done = true; ref.rts = jsPsych.data.get().select("rt").values; });
</script></body></html>"""

WAIT = """async (due) => {
  while (performance.now() < due - 4) await new Promise((r) => setTimeout(r, 1));
  while (performance.now() < due) {}
  return performance.now();
}"""


def ours(export_dir: Path, subject: str, browser: str) -> tuple[list[float], list[float]]:
    run = run_browser_session(export_dir, subject, PageRun(speed=1.0, timeout_s=600, browser=browser))
    if run.state != "finished":
        raise SystemExit(f"the session did not finish in {browser}: {run.state} {run.error}")
    rows, intervals = [], []
    for line in run.records.splitlines():
        body = json.loads(json.loads(line)["body"])
        if body["type"] == "trial":
            rows.append(body["row"])
            intervals += body["frame_intervals_ms"]
    events = [1000 * r["onset_time"] + 1000 * t for r in rows for t, _ in r["clicks"]]
    sent = [c["sent"] for c in run.clicks]
    if len(events) != len(sent):
        raise SystemExit(f"{len(events)} recorded clicks for {len(sent)} sent")
    return [e - s for e, s in zip(events, sent)], intervals


BUTTON = "() => { const r = document.querySelector('.jspsych-btn').getBoundingClientRect(); " \
         "return [r.x + r.width / 2, r.y + r.height / 2]; }"


def reference(folder: Path, n: int, rng: random.Random, browser: str) -> list[float]:
    sent = []
    with static_server(folder) as base, browser_page(browser, (1280, 800)) as page:
        page.goto(base + "index.html")
        for _ in range(n):
            onset = None
            while onset is None:
                onset = page.evaluate("() => ref.onset")
                time.sleep(0.001)
            page.evaluate("() => { ref.onset = null; }")
            x, y = page.evaluate(BUTTON)
            t = page.evaluate(WAIT, onset + rng.uniform(300, 800))
            page.click(x, y)
            sent.append(t - onset)
        while not page.evaluate("() => ref.done"):
            time.sleep(0.01)
        rts = page.evaluate("() => ref.rts")
    return [rt - s for rt, s in zip(rts, sent)]


def stats(values: list[float]) -> dict:
    return {"mean": statistics.mean(values), "sd": statistics.stdev(values), "median": statistics.median(values),
            "min": min(values), "max": max(values), "n": len(values)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--reference-trials", type=int, default=30)
    args = ap.parse_args()
    if find_chromium() is None or find_firefox() is None or not (JSPSYCH / "dist").is_dir():
        sys.exit("needs Chromium and Firefox ESR (apt-get install chromium firefox-esr) and jsPsych "
                 "(npm ci --prefix experiment/online/web)")
    work = Path(tempfile.mkdtemp(prefix="bench-online-"))
    try:
        proto_path = work / "timing.toml"
        proto_path.write_text(TIMING)
        protocol = load_protocol(proto_path)
        stim, _ = build_set(protocol, walks_from_dataset("demo", protocol), work / "set", progress=False)
        subjects = [f"{k:02d}" for k in range(1, 2 * args.rounds + 1)]
        out = export(protocol, stim, work / "export", subjects, sessions=["1"], observer=load_params(None, "template"))
        ref = work / "reference"
        ref.mkdir()
        shutil.copyfile(JSPSYCH / "dist" / "index.browser.min.js", ref / "jspsych.js")
        shutil.copyfile(JSPSYCH / "css" / "jspsych.css", ref / "jspsych.css")
        plugin = WEB / "node_modules" / "@jspsych" / "plugin-html-button-response" / "dist"
        shutil.copyfile(plugin / "index.browser.min.js", ref / "button.js")
        (ref / "index.html").write_text(REFERENCE % args.reference_trials)
        rng = random.Random(0)
        per_round = {(b, who): [] for b in BROWSERS for who in ("ours", "reference")}
        frames = {b: [] for b in BROWSERS}
        for k in range(args.rounds):
            for j, browser in enumerate(BROWSERS):
                errors, intervals = ours(out, subjects[2 * k + j], browser)
                per_round[browser, "ours"].append(stats(errors))
                frames[browser] += intervals
                per_round[browser, "reference"].append(stats(reference(ref, args.reference_trials, rng, browser)))
                print(f"round {k + 1}, {browser}: ours SD {per_round[browser, 'ours'][-1]['sd']:.3f} ms, "
                      f"reference SD {per_round[browser, 'reference'][-1]['sd']:.3f} ms", file=sys.stderr)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    def col(key, name):
        return spread([r[name] for r in per_round[key]], 2)

    rows = [[browser, who, f"{sum(r['n'] for r in per_round[browser, who])}", col((browser, who), "mean"),
             col((browser, who), "sd"), col((browser, who), "median"),
             f"{min(r['min'] for r in per_round[browser, who]):.2f} to "
             f"{max(r['max'] for r in per_round[browser, who]):.2f}"]
            for browser in BROWSERS for who in ("ours", "reference")]
    period = 1000 / 60
    frame_rows = []
    for browser in BROWSERS:
        f = sorted(frames[browser])
        frame_rows.append([browser, f"{len(f)}", f"{statistics.mean(f):.3f}", f"{statistics.stdev(f):.3f}",
                           f"{f[len(f) // 2]:.3f}", f"{f[int(0.99 * (len(f) - 1))]:.3f}", f"{f[-1]:.3f}",
                           f"{sum(v > 1.5 * period for v in f)}"])
    ratios = "; ".join(
        f"{b}: {med([r['sd'] for r in per_round[b, 'reference']]) / med([r['sd'] for r in per_round[b, 'ours']]):.1f}"
        for b in BROWSERS)
    text = "\n".join([
        f"Headless Chromium ({find_chromium()}: Playwright's mouse, CDP Input.dispatchMouseEvent) and headless Firefox "
        f"ESR ({find_firefox()}: WebDriver BiDi input.performActions), {args.rounds} rounds, each running ours and the "
        "reference in each browser; per-round figures, median (min-max) over rounds; ms.",
        "",
        "RT error of dispatched clicks (recorded RT minus the time the click was sent after onset):",
        "",
        table(["browser", "page", "clicks", "mean", "SD", "median", "range (all clicks)"], rows),
        "",
        f"SD ratio, reference / ours (ratio of medians over rounds): {ratios}. Published for jsPsych: "
        "Bridges et al. (2020) measured 3.4-7.4 ms variability (SD) of RTs across browsers with a robotic "
        "key press, through real hardware; these figures are the browser's own path from input event to "
        "record, without the keyboard, USB and OS latency that adds to theirs.",
        "",
        "Frame intervals of the search trials (requestAnimationFrame timestamps; headless browsers pace frames "
        "at 60 Hz without a display):",
        "",
        table(["browser", "n", "mean", "SD", "median", "99th pct", "max", "over 1.5 periods"], frame_rows),
    ])
    emit("online_timing", text)


if __name__ == "__main__":
    main()
