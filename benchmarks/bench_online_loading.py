"""Loading of the online experiment over a slow line: a 200-subject export of protocols/paper.toml.

Run: python benchmarks/bench_online_loading.py [--rounds 5] [--subjects 200]
(needs Chromium, playwright and `npm ci --prefix experiment/online/web`; builds the paper's set from
the built-in walkers.)

Chromium's network throttling (CDP Network.emulateNetworkConditions: 10 Mbit/s each way, 40 ms
latency), a fresh browser each round, no cache.
Ours: the page as a participant opens it, from navigation to the display check (everything loaded
and verified: index.html, jsPsych, the page's scripts, study.json, the participant's own trial list,
clips.bin), as performance.now() in the page gives it; and, fetched in that page one after another,
the three data files it needs (study.json, its own trial list, clips.bin).
Reference: what the page downloaded before issue 19, fetched the same way in the same page: study.json,
designs.json (every subject's trial list) and clips.bin.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.common import emit, med, spread, table  # noqa: E402
from experiment.online.browsers import find_chromium  # noqa: E402
from experiment.online.driver import static_server  # noqa: E402
from experiment.online.export import JSPSYCH, export  # noqa: E402
from stimuli import build_set, load_protocol, walks_from_dataset  # noqa: E402

LINE = {"offline": False, "latency": 40, "downloadThroughput": 10e6 / 8, "uploadThroughput": 10e6 / 8}
FETCH = """async (names) => {
  const t0 = performance.now();
  let bytes = 0;
  for (const n of names) bytes += (await (await fetch(n, {cache: "no-store"})).arrayBuffer()).byteLength;
  return [performance.now() - t0, bytes];
}"""


def one_round(base: str, subject: str, own: str) -> dict:
    from playwright.sync_api import sync_playwright
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=find_chromium(), headless=True, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            cdp = page.context.new_cdp_session(page)
            cdp.send("Network.enable")
            cdp.send("Network.setCacheDisabled", {"cacheDisabled": True})
            cdp.send("Network.emulateNetworkConditions", LINE)
            page.goto(f"{base}index.html?subject={subject}&pxPerCm=37.8", wait_until="commit")
            deadline = time.time() + 300
            while time.time() < deadline:
                state = page.evaluate("() => window.gait && gait.state")
                if state in ("checking", "running", "refused"):
                    break
                time.sleep(0.01)
            if state == "refused":
                raise SystemExit(page.evaluate("() => gait.error"))
            loaded = page.evaluate("() => gait.loadedMs")  # everything in and verified (experiment.js)
            fetched = page.evaluate("() => performance.getEntriesByType('resource').map((e) => e.name)")
            ours_ms, ours_bytes = page.evaluate(FETCH, ["study.json", own, "clips.bin"])
            ref_ms, ref_bytes = page.evaluate(FETCH, ["study.json", "designs.json", "clips.bin"])
        finally:
            browser.close()
    if any(n.endswith("designs.json") for n in fetched):
        raise SystemExit("the page downloaded designs.json")
    return {"page_s": loaded / 1000, "ours_s": ours_ms / 1000, "ours_mb": ours_bytes / 1e6,
            "ref_s": ref_ms / 1000, "ref_mb": ref_bytes / 1e6}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--subjects", type=int, default=200)
    args = ap.parse_args()
    if find_chromium() is None or not (JSPSYCH / "dist").is_dir():
        sys.exit("needs Chromium (apt-get install chromium) and jsPsych (npm ci --prefix experiment/online/web)")
    work = Path(tempfile.mkdtemp(prefix="bench-loading-"))
    try:
        protocol = load_protocol(ROOT / "protocols" / "paper.toml")
        stim, _ = build_set(protocol, walks_from_dataset("demo", protocol), work / "set", progress=False)
        subjects = [f"{k:03d}" for k in range(1, args.subjects + 1)]
        out = export(protocol, stim, work / "export", subjects, sessions=["1"])
        study = json.loads((out / "study.json").read_text())
        sizes = {name: (out / name).stat().st_size / 1e6 for name in ("designs.json", "clips.bin", "study.json")}
        rounds = []
        with static_server(out) as base:
            for k in range(args.rounds):
                subject = subjects[(37 * k) % len(subjects)]
                rounds.append(one_round(base, subject, study["files"]["sessions"][f"{subject}/1"]["name"]))
                print(f"round {k + 1}: page {rounds[-1]['page_s']:.2f} s, data ours {rounds[-1]['ours_s']:.2f} s, "
                      f"reference {rounds[-1]['ref_s']:.2f} s", file=sys.stderr)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    rows = [["ours: the page, navigation to the display check", "", spread([r["page_s"] for r in rounds], 2)],
            ["ours: study.json, own trial list, clips.bin", f"{rounds[0]['ours_mb']:.2f}",
             spread([r["ours_s"] for r in rounds], 2)],
            ["reference: study.json, designs.json (all), clips.bin", f"{rounds[0]['ref_mb']:.2f}",
             spread([r["ref_s"] for r in rounds], 2)]]
    ratio = med([r["ref_s"] for r in rounds]) / med([r["ours_s"] for r in rounds])
    text = "\n".join([
        f"{args.subjects} subjects x 1 session of protocols/paper.toml ({len(study['files']['sessions'])} trial lists; "
        f"designs.json {sizes['designs.json']:.2f} MB, clips.bin {sizes['clips.bin']:.2f} MB, study.json "
        f"{sizes['study.json']:.2f} MB). Headless Chromium, throttled to 10 Mbit/s and 40 ms (CDP), no cache, a fresh "
        f"browser per round; {args.rounds} rounds, median (min-max); seconds.",
        "",
        table(["what is loaded", "MB", "s"], rows),
        "",
        f"Data download, reference / ours (ratio of medians): {ratio:.1f}.",
    ])
    emit("online_loading", text)


if __name__ == "__main__":
    main()
