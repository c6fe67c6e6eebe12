"""What made a record or a report: the software's name, version and a digest of its code, and when."""
from __future__ import annotations

import datetime as dt
import hashlib
from pathlib import Path

NAME = "gait-exaggeration"
VERSION = "0.6.0"
ROOT = Path(__file__).resolve().parent.parent
# the packages whose code makes a record (analysis reads records; its reports name the version alone)
RECORDING_PACKAGES = ("core", "synthesis", "stimuli", "observers", "experiment", "simulation")


def stamp() -> str:
    """Now, as an ISO 8601 local time with its offset."""
    return dt.datetime.now(dt.timezone.utc).astimezone().isoformat(timespec="seconds")


def software() -> dict:
    """Name, version and a SHA-256 over all code that makes a record: the packages' Python source at
    every depth (experiment/online too), the page's own files and the jsPsych version the page is
    built with (package-lock.json); node_modules follows from that lock."""
    h = hashlib.sha256()
    web = ROOT / "experiment" / "online" / "web"
    files = [f for pkg in RECORDING_PACKAGES for f in (ROOT / pkg).rglob("*.py") if "node_modules" not in f.parts]
    files += [f for f in web.iterdir() if f.suffix in (".js", ".html") or f.name == "package-lock.json"]
    for f in sorted(files):
        h.update(f.relative_to(ROOT).as_posix().encode())
        h.update(f.read_bytes())
    return {"Name": NAME, "Version": VERSION, "CodeSHA256": h.hexdigest()}


def git_commit() -> str | None:
    """The checkout's commit, where the code runs from one (None from an installed copy)."""
    import subprocess
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.TimeoutExpired):
        return None
