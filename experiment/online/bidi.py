"""Firefox at the controls through WebDriver BiDi, the W3C protocol Firefox speaks itself (no
geckodriver): the system's firefox-esr started headless with --remote-debugging-port, one
WebSocket (the `websockets` package), and the few commands the driver needs: navigate, set the
viewport, call a function in the page, and input actions (pointer and keys go through Firefox's
own input handling, like Playwright's CDP input in Chromium).
"""
from __future__ import annotations

import json
import re
import subprocess
import tempfile
import threading
import time
from contextlib import contextmanager

from core.commands import CommandError

from .browsers import FIREFOX_NAMES, find_firefox

_LISTENING = re.compile(r"WebDriver BiDi listening on (ws://\S+)")
# the WebDriver key values of the schedule's keys (experiment/script.py)
_KEYS = {"space": " ", "escape": "\ue00c", "y": "y", "n": "n"}


class BiDiError(CommandError, RuntimeError):
    """Firefox answered a command with an error, or could not be started."""


class BiDiPage:
    """One browsing context of a Firefox session: what the driver does with a page."""

    def __init__(self, ws, size: tuple[int, int]):
        self.ws = ws
        self._id = 0
        self.send("session.new", {"capabilities": {}})
        self.context = self.send("browsingContext.getTree", {})["contexts"][0]["context"]
        self.viewport(size)

    def viewport(self, size: tuple[int, int], device_pixel_ratio: float = 1.0) -> None:
        """The page's size (CSS px) and device pixel ratio (what a browser zoom changes)."""
        self.send("browsingContext.setViewport", {"context": self.context, "viewport": {"width": size[0],
                                                                                        "height": size[1]},
                                                  "devicePixelRatio": device_pixel_ratio})

    def send(self, method: str, params: dict) -> dict:
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") != self._id:
                continue  # an event: none is subscribed to, but the protocol allows them
            if msg.get("type") == "error":
                raise BiDiError(f"{method}: {msg.get('error')}: {msg.get('message')}")
            return msg["result"]

    def goto(self, url: str) -> None:
        self.send("browsingContext.navigate", {"context": self.context, "url": url, "wait": "complete"})

    def reload(self) -> None:
        self.send("browsingContext.reload", {"context": self.context, "wait": "complete"})

    def evaluate(self, function: str, arg=None):
        """The value of the JavaScript function (text) called with `arg`, through JSON."""
        wrapped = f"(a) => Promise.resolve(({function})(a)).then((v) => JSON.stringify(v === undefined ? null : v))"
        args = [] if arg is None else [{"type": "number", "value": arg}]
        res = self.send("script.callFunction", {"functionDeclaration": wrapped, "arguments": args,
                                                "target": {"context": self.context}, "awaitPromise": True,
                                                "resultOwnership": "none"})
        if res.get("type") == "exception":
            raise BiDiError(f"in the page: {res['exceptionDetails'].get('text')}")
        return json.loads(res["result"]["value"])

    def click(self, x: float, y: float) -> None:
        self.send("input.performActions", {"context": self.context, "actions": [{
            "type": "pointer", "id": "mouse", "parameters": {"pointerType": "mouse"},
            "actions": [{"type": "pointerMove", "x": int(round(x)), "y": int(round(y))},
                        {"type": "pointerDown", "button": 0}, {"type": "pointerUp", "button": 0}]}]})

    def screenshot(self, path) -> None:
        import base64
        data = self.send("browsingContext.captureScreenshot", {"context": self.context})["data"]
        with open(path, "wb") as f:
            f.write(base64.b64decode(data))

    def press(self, key: str) -> None:
        value = _KEYS[key]
        self.send("input.performActions", {"context": self.context, "actions": [{
            "type": "key", "id": "keyboard", "actions": [{"type": "keyDown", "value": value},
                                                         {"type": "keyUp", "value": value}]}]})


@contextmanager
def firefox_page(size: tuple[int, int], firefox: str | None = None, start_timeout_s: float = 60):
    """A headless Firefox with one page of `size` CSS pixels, in a throw-away profile."""
    from websockets.sync.client import connect
    firefox = firefox or find_firefox()
    if firefox is None:
        raise BiDiError(f"no Firefox found (looked for {', '.join(FIREFOX_NAMES)}); apt-get install firefox-esr")
    with tempfile.TemporaryDirectory(prefix="gait-firefox-") as profile:
        # timers and frames at full rate in a page nobody looks at, as in Chromium's launch flags
        with open(f"{profile}/user.js", "w") as f:
            f.write('user_pref("dom.min_background_timeout_value", 0);\n'
                    'user_pref("layout.throttled_frame_rate", 60);\n'
                    'user_pref("app.update.disabledForTesting", true);\n')
        proc = subprocess.Popen([firefox, "--headless", "--no-remote", "--profile", profile,
                                 "--remote-debugging-port=0", "about:blank"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            url, seen, deadline = None, [], time.time() + start_timeout_s
            while url is None and time.time() < deadline:
                line = proc.stderr.readline()
                if not line and proc.poll() is not None:
                    break
                seen.append(line)
                found = _LISTENING.search(line)
                url = found.group(1) if found else None
            if url is None:
                raise BiDiError(f"{firefox} did not start WebDriver BiDi: {''.join(seen[-5:]).strip()}")
            # the rest of its output is not read: it goes to a thread that drops it, so Firefox never blocks
            threading.Thread(target=lambda: [None for _ in proc.stderr], daemon=True).start()
            with connect(url.rstrip("/") + "/session", max_size=2 ** 26) as ws:
                yield BiDiPage(ws, size)
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
