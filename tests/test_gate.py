"""The input gate: every class of hostile input is rejected and counted, before the math."""

from __future__ import annotations

import math

import pytest

from sccdc_controller.core.gate import InputGate, Verdict


def _gate() -> InputGate:
    return InputGate("plant/state", {"x": (2,), "delta": (2, 0)}, max_abs=1e9)


def test_gate_accepts_a_clean_stream_and_counts_gaps() -> None:
    g = _gate()
    assert g.check(0, 0, {"x": (0.4, 20.0), "delta": ()}) is Verdict.NEW
    assert g.check(1, 100, {"x": (0.41, 19.0), "delta": (1.0, 2.0)}) is Verdict.NEW
    assert g.check(5, 500, {"x": (0.42, 18.0), "delta": ()}) is Verdict.NEW
    assert g.counters.gaps == 1 and g.counters.accepted == 3 and g.counters.rejected_total == 0


def test_identical_repeat_is_a_retransmission_and_a_changed_repeat_is_rejected() -> None:
    g = _gate()
    g.check(3, 300, {"x": (1.0, 2.0), "delta": ()})
    assert g.check(3, 300, {"x": (1.0, 2.0), "delta": ()}) is Verdict.REPEAT
    assert g.check(3, 300, {"x": (1.0, 2.5), "delta": ()}) is Verdict.REJECT
    assert g.counters.rejected == {"repeated_seq": 1}


@pytest.mark.parametrize(
    ("fields", "seq", "stamp", "reason"),
    [
        ({"x": (math.nan, 0.0), "delta": ()}, 11, 1100, "non_finite"),
        ({"x": (math.inf, 0.0), "delta": ()}, 11, 1100, "non_finite"),
        ({"x": (0.0, -math.inf), "delta": ()}, 11, 1100, "non_finite"),
        ({"x": (1e308, 0.0), "delta": ()}, 11, 1100, "magnitude"),
        ({"x": (0.0,), "delta": ()}, 11, 1100, "length"),
        ({"x": (), "delta": ()}, 11, 1100, "length"),
        ({"x": (0.0, 0.0, 0.0), "delta": ()}, 11, 1100, "length"),
        ({"x": (0.0, 0.0), "delta": (math.nan, 0.0)}, 11, 1100, "non_finite"),
        ({"x": (0.0, 0.0), "delta": ()}, 9, 1100, "reordered"),
        ({"x": (0.0, 0.0), "delta": ()}, 11, 900, "stamp_backwards"),
    ],
)
def test_each_hostile_class_is_rejected_with_its_reason(fields: dict, seq: int, stamp: int, reason: str) -> None:
    g = _gate()
    g.check(10, 1000, {"x": (0.1, 0.2), "delta": ()})
    assert g.check(seq, stamp, fields) is Verdict.REJECT
    assert g.counters.rejected == {reason: 1}
    # a rejected message changes nothing: the next valid sample is accepted as usual
    assert g.check(11, 1100, {"x": (0.1, 0.2), "delta": ()}) is Verdict.NEW
