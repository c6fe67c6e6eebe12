"""Pairing glfw clicks with the X server's raw presses, on a simulated clock."""
import threading
from collections import deque

import pytest

from experiment.inputs import RawButtonClock


def clock_with(presses):
    """A RawButtonClock without an X connection, holding (server time, receipt time) presses."""
    raw = RawButtonClock.__new__(RawButtonClock)
    raw.presses = deque(presses)
    raw._lock = threading.Lock()
    return raw


def test_two_clicks_in_one_frame_each_get_their_own_press():
    # presses at 10.000 and 10.006 s, both handled by glfw in the frame that polled at 10.016 s
    raw = clock_with([(10.000, 10.0004), (10.006, 10.0063)])
    first = raw.match(9.99, 10.016)
    second = raw.match(9.99, 10.016)
    assert first == (pytest.approx(10.0002), "x-server")
    assert second == (pytest.approx(10.00615), "x-server")
    assert raw.match(9.99, 10.016) is None


def test_older_unpaired_presses_are_dropped_not_matched():
    raw = clock_with([(5.0, 5.0001), (10.0, 10.0002)])  # the first was a click outside the window
    assert raw.match(9.0, 10.01) == (pytest.approx(10.0001), "x-server")


def test_a_server_clock_off_the_session_clock_is_labelled_receipt():
    # a server timestamp 2 s away from its receipt: not CLOCK_MONOTONIC; the receipt time is used and said
    raw = clock_with([(8.0, 10.0003)])
    assert raw.match(7.0, 10.01) == (pytest.approx(10.0003), "receipt")


def test_no_press_yet_gives_none():
    assert clock_with([]).match(0.0, 1.0) is None
    assert clock_with([(2.0, 2.0)]).match(0.0, 1.0) is None
