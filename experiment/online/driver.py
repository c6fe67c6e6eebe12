"""A browser at the controls of an exported experiment: the system's Chromium, driven with
Playwright, on a static server on 127.0.0.1. For the end-to-end test, the timing benchmark and
demos; participants use their own browser.

The page runs with ?autopilot=external: it draws everything itself and publishes, for each click
the model observer (export_online --autopilot) makes, where and when it is due (window.gait.pending);
the driver waits in the page until that moment and clicks there with Playwright's mouse, which goes
through Chromium's input pipeline like a real mouse's (CDP Input.dispatchMouseEvent).
"""
from __future__ import annotations

import shutil
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


class _Quiet(SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:
        pass


@contextmanager
def static_server(folder: Path):
    """Serve `folder` on 127.0.0.1 (a free port); yields the base URL."""
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), partial(_Quiet, directory=str(folder)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    finally:
        httpd.shutdown()
        httpd.server_close()


@dataclass
class BrowserRun:
    """What a driven session produced: the page's result lines, the clicks the driver made
    ({trial, pos, due, sent}: ms on the page's clock), the page's last state and error."""

    records: str
    clicks: list[dict] = field(default_factory=list)
    state: str = ""
    error: str | None = None
    collected: object = None  # what the `collect` expression gave at the end


_WAIT_DUE = """async (due) => {
  while (performance.now() < due - 4) await new Promise((r) => setTimeout(r, 1));
  while (performance.now() < due) {}
  return performance.now();
}"""


def run_browser_session(export_dir: Path, subject: str, session: str = "1", speed: float = 1.0,
                        px_per_cm: float = 37.8, size: tuple[int, int] = (1280, 800), timeout_s: float = 600,
                        chromium: str | None = None, collect: str | None = None,
                        reload_after_clicks: int | None = None) -> BrowserRun:
    """Run one whole session of an export with the model observer's clicks; returns its records.
    collect: a JavaScript expression evaluated in the page at the end (for checks);
    reload_after_clicks: reload the page once after that many clicks (a participant's reload)."""
    from playwright.sync_api import sync_playwright
    chromium = chromium or find_chromium()
    if chromium is None:
        raise RuntimeError(f"no Chromium found (looked for {', '.join(CHROMIUM_NAMES)}); apt-get install chromium")
    clicks = []
    with static_server(Path(export_dir)) as base, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, headless=True,
                                     args=["--no-sandbox", "--disable-background-timer-throttling",
                                           "--disable-renderer-backgrounding"])
        try:
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            page.goto(f"{base}index.html?subject={subject}&session={session}&speed={speed:g}"
                      f"&pxPerCm={px_per_cm:g}&autopilot=external")
            deadline = time.time() + timeout_s
            state = {}
            while time.time() < deadline:
                state = page.evaluate("() => ({state: window.gait && gait.state, pending: window.gait && gait.pending,"
                                      " error: window.gait && gait.error})")
                if state["state"] in ("finished", "refused"):
                    break
                pending = state["pending"]
                if pending:
                    sent = page.evaluate(_WAIT_DUE, pending["due"])
                    page.mouse.click(pending["x"], pending["y"])
                    page.evaluate("() => gait.clicked()")
                    clicks.append({"trial": pending["trial"], "pos": pending["pos"], "due": pending["due"], "sent": sent})
                    if reload_after_clicks is not None and len(clicks) == reload_after_clicks:
                        page.reload()
                else:
                    time.sleep(0.002)
            records = page.evaluate("() => gait.records ? gait.records() : ''") if state.get("state") != "refused" else ""
            collected = page.evaluate(f"() => ({collect})") if collect else None
            return BrowserRun(records, clicks, state.get("state") or "", state.get("error"), collected)
        finally:
            browser.close()
