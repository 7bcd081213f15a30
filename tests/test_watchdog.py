"""The watchdog's books (core, no middleware): when the law may act, and what is sent instead."""

from __future__ import annotations

from sccdc_controller.core.watchdog import Mode, Watchdog, WatchdogParams

DT = 2e-3


def _watchdog(safe_mode: str = "hold", recover: int = 4, max_age_periods: float = 3.0) -> Watchdog:
    return Watchdog(WatchdogParams(deadline_s=5 * DT, max_age_s=max_age_periods * DT, lease_s=0.5,
                                   recover_samples=recover, safe_mode=safe_mode))


def _feed(w: Watchdog, seqs: range, t0: float = 0.0) -> list[Mode]:
    return [w.sample(t0 + k * DT, k, t0 + k * DT) for k in seqs]


def test_fresh_samples_let_the_law_act() -> None:
    w = _watchdog()
    assert set(_feed(w, range(20))) == {Mode.NOMINAL}
    assert w.episodes == []


def test_stale_input_enters_safe_mode_once_and_holds_the_last_fresh_command() -> None:
    w = _watchdog()
    _feed(w, range(5))
    w.acted(1.25)
    assert w.stale(0.1, "deadline missed") is True
    assert w.stale(0.11, "lost liveliness") is False  # the same episode
    assert w.mode is Mode.SAFE and len(w.episodes) == 1
    assert w.safe_command() == 1.25
    assert w.episodes[0].last_fresh_s == 4 * DT


def test_the_watchdog_is_armed_by_the_first_fresh_sample() -> None:
    w = _watchdog()
    assert w.stale(0.0, "deadline missed before the plant started") is False
    assert w.mode is Mode.NOMINAL
    _feed(w, range(1))
    assert w.stale(0.1, "deadline missed") is True


def test_a_disarmed_watchdog_ignores_the_silence_after_the_last_sample() -> None:
    w = _watchdog()
    _feed(w, range(10))
    w.disarm()
    assert w.stale(1.0, "the plant stopped at the end of the run") is False
    assert w.mode is Mode.NOMINAL


def test_zero_safe_mode_commands_zero() -> None:
    w = _watchdog(safe_mode="zero")
    _feed(w, range(1))
    w.acted(3.0)
    w.stale(0.0, "deadline missed")
    assert w.safe_command() == 0.0


def test_recovery_needs_the_configured_number_of_fresh_samples_without_a_stale_event() -> None:
    w = _watchdog(recover=4)
    _feed(w, range(3))
    w.stale(1.0, "deadline missed")
    # lost samples in between (10, 11, 13) do not matter; a stale event does
    assert [w.sample(1.0 + k * DT, k, 1.0 + k * DT) for k in (10, 11, 13)] == [Mode.SAFE] * 3
    w.stale(1.1, "deadline missed")
    assert [w.sample(1.2 + k * DT, k, 1.2 + k * DT) for k in (20, 22, 23)] == [Mode.SAFE] * 3
    assert w.sample(1.2 + 25 * DT, 25, 1.2 + 25 * DT) is Mode.RECOVERING  # 4th: check feasibility
    w.recovered(1.3)
    assert w.mode is Mode.NOMINAL and w.episodes[0].recovered_s == 1.3


def test_a_stale_event_while_recovering_restarts_the_count() -> None:
    w = _watchdog(recover=3)
    _feed(w, range(1))
    w.stale(0.0, "deadline missed")
    _feed(w, range(1, 2))
    w.stale(0.5, "deadline missed again")
    assert len(w.episodes) == 1 and w.episodes[0].reason == "deadline missed again"
    assert _feed(w, range(2, 4), t0=0.5) == [Mode.SAFE, Mode.SAFE]
    assert w.sample(0.5 + 4 * DT, 4, 0.5 + 4 * DT) is Mode.RECOVERING


def test_a_sample_older_than_the_age_limit_is_stale() -> None:
    w = _watchdog(max_age_periods=3.0)
    _feed(w, range(3))
    # sampled at 3 DT, arrives 4 periods later: older than 3 periods
    assert w.sample(7 * DT, 3, 3 * DT) is Mode.SAFE
    assert "old" in w.episodes[0].reason
    off = _watchdog(max_age_periods=0.0)
    assert off.sample(7 * DT, 0, 0.0) is Mode.NOMINAL  # 0 disables the age check


def test_expired_reports_a_missing_sample_after_the_deadline_only_when_armed_and_nominal() -> None:
    w = _watchdog()
    assert not w.expired(10.0)  # nothing arrived yet: not armed
    _feed(w, range(3))
    last = 2 * DT
    assert not w.expired(last + 5 * DT)  # exactly the deadline: not beyond it
    assert w.expired(last + 5 * DT + 1e-6)
    w.stale(1.0, "deadline missed")
    assert not w.expired(2.0)  # already in safe mode
