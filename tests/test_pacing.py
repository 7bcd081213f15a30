"""The lockstep recorder's sample-time watermark (core.pacing), without ROS."""

from __future__ import annotations

import pytest

from sccdc_controller.core.pacing import SamplePacer

MS = 1_000_000  # ns


def test_a_lagging_topic_holds_back_the_later_samples_of_the_others() -> None:
    pacer = SamplePacer(["state", "command"], hold_s=0.5)
    for k in range(300):
        pacer.seen("command", k * MS, 0.01)
    for k in range(100):
        pacer.seen("state", k * MS, 0.01)
    assert pacer.mark(0.02) == 99 * MS  # the states' latest: commands 100-299 wait for theirs
    pacer.seen("state", 250 * MS, 0.03)
    assert pacer.mark(0.03) == 250 * MS


def test_a_topic_silent_for_hold_s_of_wall_time_no_longer_holds_the_others_back() -> None:
    pacer = SamplePacer(["state", "status"], hold_s=0.5)
    pacer.seen("state", 40 * MS, 1.0)
    pacer.seen("status", 41 * MS, 1.2)  # a failure: the last status, one sample on; the loop stops
    assert pacer.mark(1.4) == 40 * MS
    assert pacer.mark(1.5) == 41 * MS  # the state has been silent 0.5 s
    assert pacer.mark(1.8) is None  # nothing active: no limit


def test_a_topic_not_heard_from_yet_and_an_unpaced_topic_hold_nobody_back() -> None:
    pacer = SamplePacer(["state", "estimate"], hold_s=0.5)
    assert pacer.mark(0.0) is None
    pacer.seen("diagnostics", 5 * MS, 0.0)  # not paced
    pacer.seen("state", 3 * MS, 0.0)
    assert pacer.mark(0.1) == 3 * MS


def test_an_older_sample_again_does_not_move_a_topics_mark_back() -> None:
    pacer = SamplePacer(["state"], hold_s=0.5)
    pacer.seen("state", 9 * MS, 0.0)
    pacer.seen("state", 4 * MS, 0.1)  # a retransmission taken late
    assert pacer.mark(0.1) == 9 * MS


@pytest.mark.parametrize("hold_s", [0.0, -1.0, float("nan")])
def test_a_pacer_refuses_a_hold_that_is_not_positive(hold_s: float) -> None:
    with pytest.raises(ValueError, match="hold_s"):
        SamplePacer(["state"], hold_s)
