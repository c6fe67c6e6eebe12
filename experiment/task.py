"""The gait search task, defined once: what a session shows, in what order, for how long, how it
looks, and what each key and click does.

`run_session` executes it (experiment/session.py). `export_online` writes `definition(protocol)`
into study.json as "task", and the page (web/gait-search.js, web/experiment.js) interprets that
object: the page holds the means to draw and time (canvas, requestAnimationFrame), and no rule or
constant of the task.

The definition (a JSON object):

    layout     the search display's geometry in degrees (experiment/layout.py); a click belongs to
               the position whose box holds it (the box's outline, drawn or not, the cell less
               look.box_line_px / 2 on each side), edges included; between two boxes it belongs to
               none, as outside the grid.
    look       drawing constants. Sizes in degrees of visual angle are multiplied by the layout's
               pixels per degree and scale; `*_px` are pixels; colours RGB 0-1.
    sequence   the screens around the trials: `first` before the first trial of a run (`resumed`
               when the run continues a session), `between` (the first rule that matches two
               consecutive trials, comparing a field of the trial list), `last` after the last trial,
               shown for `last_timeout_s` (or until SPACE). Only the trials still to do are run.
    phases     a trial's displays in order: `hold` names the protocol's [trial] key that gives the
               phase's seconds (divided by --speed); `search` lasts until the answer or the timeout;
               a phase with `when` runs only where that [trial] key is true.
    commit     the phase after which the trial's row is written (flushed, fsynced, or sent): the
               answer is final then, and nothing shown later changes it.
    escape     Escape shows `ask` until Y or N. Y ends the session (after what is committed). N
               before the commit shows the trial again from its first phase, the row counting the
               interruption and keeping no click from before it; N after the commit goes on.
    click_mark how a click on a figure that does not end the trial is marked at once, where it was
               made, while the search goes on: {"kind", "s"} (seconds, divided by --speed), or null.
               With feedback = true it is "wrong" for feedback_s; otherwise "seen" (a blue box, no
               word: the click was taken, nothing said of right or wrong) for click_mark_s, if > 0.
    marks      how an answer is shown (with feedback = true): the answer is marked in the feedback phase: the figure
    clicked (right or wrong) or,
               after a timeout, where the target was (`reveal`), each with its word at the bottom
               of its own box (under the figure's feet, never in the box below).
    strings    every text the participant reads, in the protocol's language, made for its settings.
"""
from __future__ import annotations

from .layout import positions_deg
from .look import LOOK
from .text import STRINGS

SEQUENCE = {
    "first": "instructions",
    "resumed": "resumed",
    "between": [{"screen": "practice_done", "field": "practice", "from": True, "to": False},
                {"screen": "break", "field": "block"}],
    "last": "end",
    "last_timeout_s": 2.0,
}

PHASES = [
    {"name": "fixation", "draw": "cross", "hold": "fixation_s"},
    {"name": "target", "draw": "target", "hold": "target_s"},
    {"name": "blank", "draw": "nothing", "hold": "blank_s"},
    {"name": "search", "draw": "search"},
    {"name": "feedback", "draw": "search", "hold": "feedback_s", "when": "feedback"},
    {"name": "pause", "draw": "nothing", "hold": "iti_s"},
]

COMMIT = "search"
ESCAPE = {"key": "escape", "ask": "confirm_quit", "yes": "y", "no": "n"}
KEYS = {"go_on": "space"}
# online, a display changed during a trial (resized, zoomed, out of full screen, hidden): the message
# until it is back (out of full screen alone: the one that asks for SPACE, which asks for it again),
# then the screen that goes on (SPACE) to show the trial again
DISPLAY_CHANGED = {"restore": "display_restore", "fullscreen": "display_fullscreen", "back": "display_back"}

_NUMBERS = {
    "en": ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven", "twelve"],
    "ja": ["零", "一", "二", "三", "四", "五", "六", "七", "八", "九", "十", "十一", "十二"],
}


def strings(protocol) -> dict[str, str]:
    """Every text of the session for `protocol`: its language, its number of figures, its response
    rule. The instructions say what the session will do; nothing else in them is fixed."""
    lang = protocol.display.language
    base = STRINGS[lang]
    words = _NUMBERS[lang]
    n = protocol.figures
    out = {k: v for k, v in base.items() if not k.startswith("instructions_")}
    mark = click_mark(protocol.trial)
    if protocol.trial.response == "single_choice":
        rule = base["instructions_single"]
    else:
        rule = base["instructions_until_correct" if mark is None else f"instructions_mark_{mark['kind']}"]
    out["instructions"] = base["instructions"].format(figures=words[n] if n < len(words) else str(n), rule=rule)
    return out


def click_mark(trial) -> dict | None:
    """The mark of a click that does not end the trial, for the protocol's [trial] section."""
    if trial.feedback:
        return {"kind": "wrong", "s": trial.feedback_s}
    return {"kind": "seen", "s": trial.click_mark_s} if trial.click_mark_s > 0 else None


def between(a, b) -> str | None:
    """The screen shown between consecutive trials a and b (TrialSpecs or dicts), or None."""
    get = (lambda t, f: t[f]) if isinstance(a, dict) else getattr
    for rule in SEQUENCE["between"]:
        x, y = get(a, rule["field"]), get(b, rule["field"])
        if x != y and ("from" not in rule or (x == rule["from"] and y == rule["to"])):
            return rule["screen"]
    return None


def definition(protocol) -> dict:
    """The task as the page receives it (JSON): see the module notes."""
    return {"look": LOOK, "layout": positions_deg(protocol.display, protocol.figures), "sequence": SEQUENCE,
            "phases": PHASES, "commit": COMMIT, "escape": ESCAPE,
            "click_mark": click_mark(protocol.trial), "keys": KEYS, "display_changed": DISPLAY_CHANGED,
            "strings": strings(protocol)}
