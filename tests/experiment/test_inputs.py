"""Pairing glfw clicks with the X server's raw presses, on a simulated clock."""
import threading
from collections import deque

import pytest

from experiment.inputs import RawButtonClock


def clock_with(presses):
    """A RawButtonClock without an X connection, holding (server ms, receipt time) presses."""
    raw = RawButtonClock.__new__(RawButtonClock)
    raw.presses = deque(RawButtonClock.press_time(ms, received) for ms, received in presses)
    raw._lock = threading.Lock()
    return raw


def test_two_clicks_in_one_frame_each_get_their_own_press():
    # presses at 10.000 and 10.006 s, both handled by glfw in the frame that polled at 10.016 s
    raw = clock_with([(10000, 10.0004), (10006, 10.0063)])
    first = raw.match(9.99, 10.016)
    second = raw.match(9.99, 10.016)
    assert first == (pytest.approx(10.0002), "x-server")
    assert second == (pytest.approx(10.00615), "x-server")
    assert raw.match(9.99, 10.016) is None


def test_older_unpaired_presses_are_dropped_not_matched():
    raw = clock_with([(5000, 5.0001), (10000, 10.0002)])  # the first was a click outside the window
    assert raw.match(9.0, 10.01) == (pytest.approx(10.0001), "x-server")


def test_a_server_clock_off_the_session_clock_is_labelled_receipt():
    # a server timestamp 2 s away from its receipt: not CLOCK_MONOTONIC; the receipt time is used and said
    raw = clock_with([(8000, 10.0003)])
    assert raw.match(7.0, 10.01) == (pytest.approx(10.0003), "receipt")


def test_a_receipt_press_received_after_glfw_delivered_it_still_pairs():
    # the listener thread got the press 5 ms after glfw's poll; its server clock is unusable
    raw = clock_with([(1, 10.015)])
    assert raw.match(9.99, 10.010) == (pytest.approx(10.015), "receipt")


def test_the_servers_millisecond_counter_is_unwrapped():
    # 49.7 days of uptime: CLOCK_MONOTONIC is past 2**32 ms, the server's 32-bit counter has wrapped
    period = 2 ** 32 / 1000.0
    for uptime in (period + 12.0, 3 * period + 0.5, period - 0.0005):
        ms = int(round(uptime * 1000)) % 2 ** 32
        raw = clock_with([(ms, uptime + 0.0004), ((ms + 6) % 2 ** 32, uptime + 0.0064)])
        first = raw.match(uptime - 0.02, uptime + 0.016)
        second = raw.match(uptime - 0.02, uptime + 0.016)
        assert first[1] == second[1] == "x-server"
        assert abs(first[0] - uptime) < 0.001 and abs(second[0] - (uptime + 0.006)) < 0.001


def test_no_press_yet_gives_none():
    assert clock_with([]).match(0.0, 1.0) is None
    assert clock_with([(2000, 2.0)]).match(0.0, 1.0) is None
