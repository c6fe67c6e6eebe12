"""How long choosing an adaptive trial's level takes, in the lab and in the page (issue 47: under 20 ms).

Run: python benchmarks/bench_adaptive.py [--rounds 5]
Each round, a fresh Python process (experiment/adaptive.py, as run_session calls it), a fresh node
process and a fresh page in headless Chromium (experiment/online/web/adaptive.js, the page's chooser,
loaded as the page loads it; Playwright, as the online tests drive it) each time 50 choices after
histories of 9, 73, 145 and 289 main trials (each next trial an adaptive one; the same histories and
seed in all, the shipped settings) and give their median; printed: per history, the median over
rounds and the range. No reference: no tool a lab uses chooses levels for the lowest point of a continuous
response.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LENGTHS = (9, 73, 145, 289)  # each the place of an adaptive trial (72, 144 and 288 are fixed ones)

PYTHON = r"""
import json, sys, time
from experiment.adaptive import AdaptiveSettings, choose
histories = json.loads(sys.stdin.read())
s, out = AdaptiveSettings(), {}
for n, h in histories.items():
    times = []
    for _ in range(50):
        t = time.perf_counter(); choose(h, 12345, s); times.append(1e3 * (time.perf_counter() - t))
    out[n] = sorted(times)[25]
print(json.dumps(out))
"""

NODE = r"""
const adaptive = require(process.argv[1]);
let text = "";
process.stdin.on("data", (d) => (text += d)).on("end", () => {
  const histories = JSON.parse(text), settings = JSON.parse(process.argv[2]), out = {};
  for (const [n, h] of Object.entries(histories)) {
    const times = [];
    for (let i = 0; i < 50; i++) {
      const t = process.hrtime.bigint(); adaptive.choose(h, 12345, settings);
      times.push(Number(process.hrtime.bigint() - t) / 1e6);
    }
    out[n] = times.sort((a, b) => a - b)[25];
  }
  console.log(JSON.stringify(out));
});
"""


BROWSER = r"""
([histories, settings]) => {
  const out = {};
  for (const [n, h] of Object.entries(histories)) {
    const times = [];
    for (let i = 0; i < 50; i++) {
      const t = performance.now(); window.gait.adaptive.choose(h, 12345, settings);
      times.push(performance.now() - t);
    }
    out[n] = times.sort((a, b) => a - b)[25];
  }
  return out;
}
"""


def in_chromium(data: str, settings: str) -> dict | None:
    """One round in a fresh page of headless Chromium (None where there is none to drive)."""
    from experiment.online.browsers import find_chromium
    if find_chromium() is None:
        return None
    from experiment.online.driver import chromium_browser
    context = chromium_browser().new_context()
    try:
        page = context.new_page()
        page.set_content("<!DOCTYPE html><html><body></body></html>")
        page.add_script_tag(content=(ROOT / "experiment/online/web/adaptive.js").read_text())
        return page.evaluate(BROWSER, [json.loads(data), json.loads(settings)])
    finally:
        context.close()


def histories() -> dict[str, list]:
    rng = np.random.default_rng(47)
    levels = np.arange(-4, 4.25, 0.25)
    return {str(n): [[float(m), float(np.exp(rng.normal(0.5, 0.3)))] for m in rng.choice(levels, n)] for n in LENGTHS}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from experiment.adaptive import AdaptiveSettings
    data = json.dumps(histories())
    settings = json.dumps(AdaptiveSettings().as_dict())
    node = shutil.which("node")
    rows: dict[str, dict[str, list[float]]] = {"lab (Python)": {}, "page (node)": {}, "page (headless Chromium)": {}}
    for _ in range(args.rounds):
        done = subprocess.run([sys.executable, "-c", PYTHON], input=data, capture_output=True, text=True, cwd=ROOT,
                              check=True)
        for n, ms in json.loads(done.stdout).items():
            rows["lab (Python)"].setdefault(n, []).append(ms)
        if node:
            done = subprocess.run([node, "-e", NODE, str(ROOT / "experiment/online/web/adaptive.js"), settings],
                                  input=data, capture_output=True, text=True, check=True)
            for n, ms in json.loads(done.stdout).items():
                rows["page (node)"].setdefault(n, []).append(ms)
        for n, ms in (in_chromium(data, settings) or {}).items():
            rows["page (headless Chromium)"].setdefault(n, []).append(ms)
    lines = ["<!-- begin: adaptive -->",
             f"`python benchmarks/bench_adaptive.py --rounds {args.rounds}`: ms to choose one trial's level (the "
             "median of 50 choices in a fresh process each round; median over rounds, and range), the shipped "
             "settings (256 draws, 33 candidates); the budget is 20 ms.", "",
             "| where | " + " | ".join(f"after {n} trials" for n in LENGTHS) + " |",
             "|---|" + "---|" * len(LENGTHS)]
    for where, by in rows.items():
        if by:
            lines.append(f"| {where} | " + " | ".join(f"{np.median(by[str(n)]):.2f} ({min(by[str(n)]):.2f}-"
                                                     f"{max(by[str(n)]):.2f})" for n in LENGTHS) + " |")
        else:
            lines.append(f"| {where} | not installed here | | | |")
    worst = max(np.median(v) for by in rows.values() for v in by.values())
    lines += ["", f"Slowest median: {worst:.2f} ms, {20 / worst:.0f} times inside the 20 ms budget. A page's "
              "clock (performance.now) is coarsened to 0.1 ms in Chromium, so its figures are multiples of it.",
              "<!-- end: adaptive -->"]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
