"""Holds and animation counted in frames when the display's swaps are locked to its refresh."""
import numpy as np
import pytest

from experiment.display import open_display
from experiment.figure_bank import FigureBank
from experiment.inputs import Inputs
from experiment.layout import make_layout
from experiment.session import Session


@pytest.fixture
def session_on(demo_set, demo_protocol):
    made = []

    def make(vsync: bool):
        display = open_display("offscreen", size=(320, 240), display_rate=60.0)
        display.vsync = vsync  # offscreen swaps wait for nothing: as if each came at the refresh
        p = demo_protocol
        layout = make_layout(p.display, p.monitor, p.figures, display.size, screen_width_px=display.screen_width_px)
        figures = FigureBank(demo_set, {(demo_set.targets[0], None)}, p.display.view_azimuth_deg, layout.figure_px,
                             bone_px=2.0, joint_px=2.0, colour=p.display.figure_colour)
        s = Session(p, display, Inputs(display), layout, figures)
        made.append(s)
        return s
    yield make
    for s in made:
        s.display.close()


def test_with_vsync_a_hold_is_a_whole_number_of_frames_and_animation_counts_them(session_on):
    s = session_on(True)
    assert s.frame_timing == "frames"
    for seconds, frames in ((0.5, 30), (0.3, 18), (0.7, 42), (0.001, 1)):
        seen = []
        s._hold(seconds, lambda t: seen.append(t) or ([], ()))
        assert len(seen) == frames
        np.testing.assert_allclose(seen, np.arange(frames) / 60.0)


def test_without_vsync_a_hold_follows_the_clock(session_on):
    s = session_on(False)
    assert s.frame_timing == "clock"
    seen = []
    s._hold(0.5, lambda t: seen.append(t) or ([], ()))
    # the clock's times, paced at the display rate (never more frames than it gives), whatever a loaded
    # machine does to each frame's length; how evenly is the render benchmark's to measure
    assert 5 <= len(seen) <= 33 and np.all(np.diff(seen) > 0)
    assert seen[0] < 0.1 and 0.3 < seen[-1] < 0.5
