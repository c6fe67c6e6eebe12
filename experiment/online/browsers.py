"""The browsers this machine has, as the drivers (driver.py: Chromium through Playwright; bidi.py:
Firefox through WebDriver BiDi) look for them: the first of each program's usual names on PATH."""
from __future__ import annotations

import shutil

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
FIREFOX_NAMES = ("firefox-esr", "firefox")


def _first_on_path(names) -> str | None:
    return next((path for path in map(shutil.which, names) if path), None)


def find_chromium() -> str | None:
    return _first_on_path(CHROMIUM_NAMES)


def find_firefox() -> str | None:
    return _first_on_path(FIREFOX_NAMES)
