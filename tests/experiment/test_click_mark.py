"""A click that does not end an until-correct trial is seen: without feedback, a blue box where it was
made for click_mark_s, no word, and the instructions say so (issue 44)."""
import json

import numpy as np
from PIL import Image

from experiment import run_session_cli
from experiment.layout import make_layout
from experiment.look import LOOK
from experiment.task import click_mark, strings
from stimuli import load_protocol
from stimuli.protocol import Trial

from ..conftest import SMALL

SIZE = (1280, 800)


def _schedule():
    return [{"on": "screen:instructions", "after_s": 0.3, "key": "space"},
            {"on": "search", "trial": 1, "after_s": 0.2, "click": "other"},
            {"on": "search", "trial": 1, "after_s": 0.5, "shot": "seen"},
            {"on": "search", "trial": 1, "after_s": 2.0, "shot": "gone"},
            {"on": "search", "trial": 1, "after_s": 2.3, "click": "target"},
            {"on": "pause", "trial": 1, "after_s": 0.1, "key": "escape"},
            {"on": "confirm", "after_s": 0.2, "key": "y"}]


def _seen_in_boxes(png, protocol) -> list[int]:
    layout = make_layout(protocol.display, protocol.monitor, protocol.figures, SIZE, screen_width_px=SIZE[0])
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    near = (np.abs(img - np.array(LOOK["colours"]["seen"]) * 255) < 20).all(axis=-1)
    w, h = layout.cell
    return [int(near[int(cy - h / 2):int(cy + h / 2), int(cx - w / 2):int(cx + w / 2)].sum()) for cx,
            cy in layout.centres]


def test_a_wrong_click_shows_a_blue_box_there_for_a_moment(small, tmp_path):
    path = tmp_path / "marked.toml"
    path.write_text(SMALL.replace("feedback = true", "feedback = false\nclick_mark_s = 1.0"))
    protocol = load_protocol(path)
    assert click_mark(protocol.trial) == {"kind": "seen", "s": 1.0}
    assert "blue box" in strings(protocol)["instructions"]
    (tmp_path / "schedule.json").write_text(json.dumps(_schedule()))
    shots = tmp_path / "shots"
    assert run_session_cli.main(["--subject", "01", "--protocol", str(path), "--stimuli", str(small[1].path),
                     "--results", str(tmp_path / "results"), "--offscreen", "--size", "1280x800",
                     "--replay", str(tmp_path / "schedule.json"), "--screenshots",
                     str(shots)]) == 1  # stopped after trial 1
    tsv = next((tmp_path / "results").rglob("*_beh.tsv"))
    header, row = [line.split("\t") for line in tsv.read_text().splitlines()[:2]]
    clicks = json.loads(dict(zip(header, row))["clicks"])
    wrong = clicks[0][1]
    assert len(clicks) == 2 and wrong != clicks[1][1]
    seen = _seen_in_boxes(shots / "seen.png", protocol)
    assert seen[wrong] > 500 and sum(seen) - seen[wrong] <= 2, seen  # the box outline, there and only there
    assert sum(_seen_in_boxes(shots / "gone.png", protocol)) <= 2  # gone after its second


def test_the_mark_follows_the_protocol():
    assert click_mark(Trial(click_mark_s=0)) is None
    assert click_mark(Trial(feedback=True, feedback_s=0.6)) == {"kind": "wrong", "s": 0.6}
    assert click_mark(Trial()) == {"kind": "seen", "s": 0.25}
