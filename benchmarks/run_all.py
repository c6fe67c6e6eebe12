"""Run the comparison benchmarks and write their tables into BENCHMARKS.md.

Run: python benchmarks/run_all.py [--only dtw bvh_fk pipeline click_timing online_timing online_loading analyze build
     outside]
     [--reference DIR]
Each script prints one Markdown section between `<!-- begin: NAME -->` and `<!-- end: NAME -->`;
this replaces the section of the same name in BENCHMARKS.md (appending it when missing) and adds
the date and the machine. click_timing needs an X server: $DISPLAY, or an Xvfb started here.
--reference: a checkout of another version for bench_pipeline, bench_analyze, bench_build and bench_outside to time
alongside ours.
"""
from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
PAGE = HERE.parent / "BENCHMARKS.md"
SCRIPTS = {"bvh_fk": ["bench_bvh_fk.py"], "dtw": ["bench_dtw.py"], "pipeline": ["bench_pipeline.py"],
           "click_timing": ["bench_click_timing.py"], "online_timing": ["bench_online_timing.py"],
           "online_loading": ["bench_online_loading.py"], "analyze": ["bench_analyze.py"],
           "build": ["bench_build.py"], "outside": ["bench_outside.py"]}


def run(name: str, extra: list[str], env: dict) -> str:
    cmd = [sys.executable, str(HERE / SCRIPTS[name][0]), *extra]
    out = subprocess.run(cmd, cwd=HERE, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{out.stderr[-3000:]}")
    found = re.search(rf"<!-- begin: {name} -->.*?<!-- end: {name} -->", out.stdout, re.S)
    if not found:
        raise SystemExit(f"{SCRIPTS[name][0]} printed no '{name}' section")
    stamp = f"Measured {dt.date.today().isoformat()} on {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}."
    return found.group(0).replace(f"<!-- begin: {name} -->\n", f"<!-- begin: {name} -->\n{stamp} ")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=list(SCRIPTS), default=list(SCRIPTS))
    ap.add_argument("--reference", help="another version's checkout, for the pipeline, analyze and build benchmarks")
    args = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=str(HERE.parent))
    xvfb = None
    if "click_timing" in args.only and not env.get("DISPLAY"):
        if not shutil.which("Xvfb"):
            raise SystemExit("click_timing needs an X server: set DISPLAY or install Xvfb")
        xvfb = subprocess.Popen(["Xvfb", ":97", "-screen", "0", "1920x1080x24", "-nolisten", "tcp"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        env["DISPLAY"] = ":97"
        time.sleep(1.0)
    try:
        page = PAGE.read_text()
        for name in args.only:
            extra = ["--reference", args.reference] if name in ("pipeline", "analyze", "build", "outside") and args.reference else []
            section = run(name, extra, env)
            pattern = re.compile(rf"<!-- begin: {name} -->.*?<!-- end: {name} -->", re.S)
            page = pattern.sub(lambda _: section, page) if pattern.search(page) else page + "\n" + section + "\n"
            print(f"{name}: done")
        PAGE.write_text(page)
    finally:
        if xvfb is not None:
            xvfb.terminate()


if __name__ == "__main__":
    main()
