"""A browser at the controls of an exported experiment: the system's Chromium, driven with
Playwright, or the system's Firefox ESR, driven through WebDriver BiDi (bidi.py), on a static server
on 127.0.0.1. For the end-to-end test, the timing benchmark and
demos; participants use their own browser.

The page runs with ?autopilot=external: it draws everything itself and publishes, for each click
the model observer (export_online --autopilot) makes, where and when it is due (window.gait.pending);
the driver waits in the page until that moment and clicks there with Playwright's mouse, which goes
through Chromium's input pipeline like a real mouse's (CDP Input.dispatchMouseEvent). With a
schedule (experiment/script.py) the page runs with ?autopilot=replay and publishes each screen and
phase as it begins; the driver turns them into the schedule's keys and clicks, sent the same way.
"""
from __future__ import annotations

import atexit
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cache, partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlencode

from ..script import Schedule
from .browsers import CHROMIUM_NAMES, find_chromium


class _Quiet(SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:
        pass


@contextmanager
def static_server(folder: Path):
    """Serve `folder` on 127.0.0.1 (a free port); yields the base URL."""
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), partial(_Quiet, directory=str(folder)))
    # shutdown() waits for the next poll: at the default 0.5 s each session would end up to 0.5 s late
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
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


_NEXT_FRAME = "() => new Promise((r) => requestAnimationFrame(() => r(performance.now())))"

# Playwright's names of the schedule's keys (experiment/script.py)
_KEYS = {"space": "Space", "escape": "Escape", "y": "y", "n": "n"}
BROWSERS = ("chromium", "firefox")


class _PlaywrightPage:
    """Chromium through Playwright, with the page methods bidi.BiDiPage has."""

    def __init__(self, page):
        self.page = page
        self._cdp = None

    def goto(self, url: str) -> None:
        self.page.goto(url)

    def reload(self) -> None:
        self.page.reload()

    def viewport(self, size: tuple[int, int], device_pixel_ratio: float = 1.0) -> None:
        """The page's size (CSS px) and device pixel ratio (what a browser zoom changes)."""
        # kept open: Chromium clears a session's device metrics override when the session detaches
        if self._cdp is None:
            self._cdp = self.page.context.new_cdp_session(self.page)
        self._cdp.send("Emulation.setDeviceMetricsOverride", {"width": size[0], "height": size[1],
                                                               "deviceScaleFactor": device_pixel_ratio,
                                                               "mobile": False})

    def fullscreen(self) -> None:
        """The page put in full screen as by a participant's key press (a request a user gesture allows)."""
        if self._cdp is None:
            self._cdp = self.page.context.new_cdp_session(self.page)
        self._cdp.send("Runtime.evaluate", {"expression": "document.documentElement.requestFullscreen()",
                                            "userGesture": True, "awaitPromise": True})

    def evaluate(self, function: str, arg=None):
        return self.page.evaluate(function, arg) if arg is not None else self.page.evaluate(function)

    def click(self, x: float, y: float) -> None:
        self.page.mouse.click(x, y)

    def press(self, key: str) -> None:
        self.page.keyboard.press(_KEYS[key])

    def screenshot(self, path: Path) -> None:
        self.page.screenshot(path=str(path))


@cache
def _playwright():
    from playwright.sync_api import sync_playwright
    pw = sync_playwright().start()  # one per thread at most: Playwright's sync API refuses a second
    atexit.register(pw.stop)
    return pw


_LAUNCHED: dict[str, object] = {}


def chromium_browser(chromium: str | None = None):
    """This process's headless Chromium (a Playwright Browser), launched at its first use and kept
    for the next: a launch costs a second or more, and each session's page gets a browser context of
    its own (its own storage, as a participant's fresh browser), closed when the session ends."""
    chromium = chromium or find_chromium()
    if chromium is None:
        raise RuntimeError(f"no Chromium found (looked for {', '.join(CHROMIUM_NAMES)}); apt-get install chromium")
    browser = _LAUNCHED.get(chromium)
    if browser is None or not browser.is_connected():
        # timers and frames at full rate in a page nobody looks at
        browser = _LAUNCHED[chromium] = _playwright().chromium.launch(
            executable_path=chromium, headless=True,
            args=["--no-sandbox", "--disable-background-timer-throttling", "--disable-renderer-backgrounding"])
    return browser


@contextmanager
def _chromium_page(size: tuple[int, int], chromium: str | None):
    context = chromium_browser(chromium).new_context(viewport={"width": size[0], "height": size[1]})
    try:
        yield _PlaywrightPage(context.new_page())
    finally:
        context.close()


def browser_page(browser: str, size: tuple[int, int], executable: str | None = None):
    """A context manager giving a page of `browser` (chromium: Playwright and CDP; firefox:
    WebDriver BiDi) with goto, reload, evaluate, click and press."""
    if browser == "firefox":
        from .bidi import firefox_page
        return firefox_page(size, executable)
    if browser != "chromium":
        raise ValueError(f"browser must be one of {', '.join(BROWSERS)}, got {browser!r}")
    return _chromium_page(size, executable)


@dataclass(frozen=True)
class PageRun:
    """How run_browser_session drives one session of an export: the link, the browser, and what it does
    beside the model observer's clicks.

    session, speed: the link's session label and speed (the export must be a testing one for speed != 1).
    px_per_cm: the calibration the link gives (skips the card); size: the viewport (px); timeout_s: the
    whole session's limit (s). browser: 'chromium' or 'firefox', executable: its binary (default: the
    system's). query: more URL parameters (a recruiting platform's). schedule: keys and clicks to replay
    instead of the observer's (experiment/script.py: the page publishes each screen and phase as it begins,
    and the same Schedule as run_session --replay's turns them into input); shots: the folder for the
    schedule's shots (PNG). collect: a JavaScript expression evaluated in the page at the end (for checks).
    reload_after_clicks: reload the page once after that many clicks (a participant's reload);
    reload_in_search: reload it once instead, while that trial's search display waits for its click.
    disturb_in_search: (trial, how) change the display once while that trial's search waits for its
    click, and put it back once the page has paused: how is 'resize' (half the size), 'zoom' (device
    pixel ratio 1.25), 'hidden' (the page told its tab is hidden: a headless browser has no tab to
    hide) or 'fullscreen' (Chromium: the session put in full screen from its start, left in the trial,
    then a SPACE pressed)."""

    session: str = "1"
    speed: float = 1.0
    px_per_cm: float = 37.8
    size: tuple[int, int] = (1280, 800)
    timeout_s: float = 600
    browser: str = "chromium"
    executable: str | None = None
    query: dict[str, str] | None = None
    schedule: list[dict] | None = None
    shots: Path | None = None
    collect: str | None = None
    reload_after_clicks: int | None = None
    reload_in_search: int | None = None
    disturb_in_search: tuple[int, str] | None = None


def run_browser_session(export_dir: Path, subject: str, run: PageRun = PageRun()) -> BrowserRun:
    """Run one whole session of an export in a browser, as `run` says, with the model observer's clicks
    or a schedule's input; returns its records. subject "" leaves the subject out of the link."""
    clicks = []
    link = {"subject": subject, "session": run.session, "speed": f"{run.speed:g}", "pxPerCm": f"{run.px_per_cm:g}",
            "autopilot": "replay" if run.schedule is not None else "external", **(run.query or {})}
    with static_server(Path(export_dir)) as base, browser_page(run.browser, run.size, run.executable) as page:
        page.goto(f"{base}index.html?{urlencode({k: v for k, v in link.items() if v != ''})}")
        if run.disturb_in_search is not None and run.disturb_in_search[1] == "fullscreen":
            page.fullscreen()  # the session in full screen from its start, as a participant's SPACE asks
        if run.schedule is not None:
            state = _replay(page, Schedule(run.schedule, run.speed), clicks, time.time() + run.timeout_s,
                            shots=run.shots)
        else:
            disturb = None
            if run.disturb_in_search is not None:
                trial, how = run.disturb_in_search
                disturb = (trial, partial(_disturb, page, run.size, how))
            state = _observer(page, clicks, time.time() + run.timeout_s, run.reload_after_clicks,
                              reload_in_search=run.reload_in_search, disturb=disturb)
        records = page.evaluate("() => gait.records ? gait.records() : ''") if state.get("state") != "refused" else ""
        collected = page.evaluate(f"() => ({run.collect})") if run.collect else None
        return BrowserRun(records, clicks, state.get("state") or "", state.get("error"), collected)


_STATE = ("() => ({state: window.gait && gait.state, pending: window.gait && gait.pending, "
          "error: window.gait && gait.error})")


_HIDDEN = """(hidden) => {
  Object.defineProperty(document, "visibilityState", { value: hidden ? "hidden" : "visible", configurable: true });
  document.dispatchEvent(new Event("visibilitychange"));
}"""


def _disturb(page, size: tuple[int, int], how: str, deadline: float) -> None:
    """Change the display as `how` says, wait until the page has paused (its click is void), put it back."""
    if how == "resize":
        page.viewport((size[0] // 2, size[1] // 2))
    elif how == "zoom":
        page.viewport(size, 1.25)
    elif how == "hidden":
        page.evaluate(_HIDDEN, True)
    elif how == "fullscreen":
        page.evaluate("() => document.exitFullscreen()")
    else:
        raise ValueError(f"disturb_in_search: how must be resize, zoom, hidden or fullscreen, got {how!r}")
    while time.time() < deadline and page.evaluate("() => gait.pending") is not None:
        time.sleep(0.01)
    if how == "hidden":
        page.evaluate(_HIDDEN, False)
    elif how == "fullscreen":
        page.press("space")  # the participant's SPACE, which asks for full screen again
    else:
        page.viewport(size)


def _observer(page, clicks: list, deadline: float, reload_after_clicks: int | None,
              *, reload_in_search: int | None = None, disturb=None, stop_after_records: int | None = None) -> dict:
    """The model observer's clicks, each where and when the page says it is due; disturb: (trial,
    function(deadline)) run once while that trial's search waits; stop_after_records: return once the
    page holds that many records (a participant who leaves)."""
    state = {}
    while time.time() < deadline:
        if stop_after_records is not None and page.evaluate("() => gait.records()").count("\n") >= stop_after_records:
            return page.evaluate(_STATE)
        state = page.evaluate(_STATE)
        if state.get("state") in ("finished", "refused"):
            break
        pending = state.get("pending")
        if pending and pending["trial"] == reload_in_search:
            reload_in_search = None
            page.reload()
        elif pending and disturb is not None and pending["trial"] == disturb[0]:
            disturb, act = None, disturb[1]
            act(deadline)
        elif pending:
            sent = page.evaluate(_WAIT_DUE, pending["due"])
            page.click(pending["x"], pending["y"])
            page.evaluate("() => gait.clicked()")
            clicks.append({"trial": pending["trial"], "pos": pending["pos"], "due": pending["due"], "sent": sent})
            if reload_after_clicks is not None and len(clicks) == reload_after_clicks:
                page.reload()
        else:
            time.sleep(0.002)
    return state


def _replay(page, schedule: Schedule, clicks: list, deadline: float, *, shots: Path | None) -> dict:
    """The schedule's keys and clicks, due from the screens and phases the page reports."""
    state, queue = {}, []
    while time.time() < deadline:
        got = page.evaluate("() => ({s: window.gait && gait.state, error: window.gait && gait.error, "
                            "events: window.gait && gait.events ? gait.events.splice(0) : [], now: performance.now()})")
        state = {"state": got.get("s"), "error": got.get("error")}  # JSON (Firefox) drops what is undefined
        for e in got.get("events") or []:
            queue += schedule.due(e["name"], e["trial"], e["target_position"], e["centres"], t=e["t"] / 1000)
        if state["state"] in ("finished", "refused"):
            break
        queue.sort(key=lambda a: a.at)
        if queue and queue[0].at * 1000 <= got["now"] + 20:
            action = queue.pop(0)
            sent = page.evaluate(_WAIT_DUE, action.at * 1000)
            if action.shot is not None:
                if shots is not None:
                    page.evaluate(_NEXT_FRAME)  # the first frame drawn once it is due, as run_session's
                    Path(shots).mkdir(parents=True, exist_ok=True)
                    page.screenshot(Path(shots) / f"{action.shot}.png")
            elif action.key is not None:
                page.press(action.key)
            else:
                page.click(*action.xy)
                clicks.append({"pos": action.pos, "due": action.at * 1000, "sent": sent})
        else:
            time.sleep(0.002)
    return state
