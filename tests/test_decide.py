"""The controller's decisions, without middleware: gains, the fallback latch, safe mode, recovery."""

from __future__ import annotations

import math

import pytest

from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.decide import ControllerCore, InnovationCheck, Kind, blf_value, margins
from sccdc_controller.core.gate import SequenceAudit, SourceCheck, stop_verdict
from sccdc_controller.core.simulate import build_loop
from sccdc_controller.core.watchdog import Watchdog, WatchdogParams

from conftest import EXAMPLES


def _core(sets: list[str] | None = None, watchdog: bool = False) -> tuple[ControllerCore, cfgmod.Config]:
    cfg = cfgmod.load(EXAMPLES / "example1.yaml", sets or [])
    loop = build_loop(cfg)
    wd = Watchdog(WatchdogParams.from_config(cfg)) if watchdog else None
    return ControllerCore(cfg, loop.plant, loop.observers.bank, loop.law, wd), cfg


X0, Q0 = (0.4, 20.0), (0.4, 0.0, 20.0, 0.0)


def test_blf_value_is_the_sum_of_the_log_barriers_and_zero_outside_them() -> None:
    b, L, z = (2.0, 3.0), (1.0, 2.0), (0.5, -1.0)
    want = 0.5 * 2.0 * math.log(1 / (1 - 0.25)) + 0.5 * 3.0 * math.log(4 / (4 - 1))
    assert blf_value(b, L, z) == pytest.approx(want, rel=1e-15)
    assert blf_value(b, L, (0.0, 0.0)) == 0.0
    assert blf_value(b, L, (1.0, 0.0)) == 0.0  # on a barrier the BLF is undefined: reported as 0
    assert margins((0.5, -50.0), (1.0, 40.0)) == [0.5, -10.0]


def test_the_first_sample_acts_with_the_law_the_offline_simulator_uses() -> None:
    core, cfg = _core()
    loop = build_loop(cfg)
    answer = core.step(0, X0, Q0)
    assert answer.kind is Kind.ACT and answer.active == "sccdc"
    assert answer.u == loop.law.compute(0.0, X0, Q0)[0]


def test_a_gain_change_takes_effect_at_the_next_sample_and_a_barrier_crossing_one_is_refused() -> None:
    core, cfg = _core()
    core.step(0, X0, Q0)
    assert core.propose(cfg.with_overrides(["sccdc.k=[120,60]"])) is None
    u_new = core.step(1, X0, Q0).u
    assert u_new == build_loop(cfg.with_overrides(["sccdc.k=[120,60]"])).law.compute(1e-4, X0, Q0)[0]
    # |z2(0)| = 51.7 at this sample: L2 = 1 would be crossed
    reason = core.propose(cfg.with_overrides(["sccdc.L=[0.5,1]"]))
    assert reason is not None and "infeasible at the current sample" in reason and "z2" in reason
    assert core.pending is None


def test_a_change_of_law_and_a_non_hurwitz_observer_are_refused() -> None:
    core, cfg = _core()
    assert "cannot change" in (core.propose(cfg.with_overrides(["controller.law=flc"])) or "")
    cfg2 = cfgmod.load(EXAMPLES / "example2.yaml")
    loop2 = build_loop(cfg2)
    core2 = ControllerCore(cfg2, loop2.plant, loop2.observers.bank, loop2.law)
    # s^3 + l1 s^2 + l2 s + l3 with l1 l2 < l3 is not Hurwitz (eq. (34)'s observer)
    assert "not Hurwitz" in (core2.propose(cfg2.with_overrides(["eso.l_position=[1,1,3]"])) or "")


def test_a_diverging_observer_latches_the_fallback_law() -> None:
    core, cfg = _core()
    flc = build_loop(cfg, "flc").law
    core.step(0, X0, Q0)
    bad_q = (0.4, 0.0, 120.0, 0.0)  # xh2 is 100 from x2: beyond 0.05 k_c2 = 2
    answer = core.step(1, X0, bad_q)
    assert answer.active == "flc (fallback)" and "observer diverging" in answer.note
    assert answer.u == flc.compute(1e-4, X0, bad_q)[0]
    # latched: a healthy estimate later does not switch back
    assert core.step(2, X0, Q0).active == "flc (fallback)"


def test_innovation_check_names_the_state_and_the_limit() -> None:
    loop = build_loop(cfgmod.load(EXAMPLES / "example1.yaml"))
    check = InnovationCheck(loop.observers.bank, (0.05, 2.0))
    assert check((0.4, 20.0), Q0) is None
    assert check((0.4, 20.0), (0.4, 0.0, 23.0, 0.0)) == "|x2 - xh2| = 3 > 2"


def test_a_barrier_crossing_fails_the_sample_and_the_core_stops_acting() -> None:
    core, _ = _core()
    answer = core.step(0, (0.4, 200.0), (0.4, 0.0, 200.0, 0.0))  # |z2| = 200 - alpha1 > L2 = 70
    assert answer.kind is Kind.FAIL and "barrier crossed: |z2|" in answer.reason
    assert core.failed is not None


def test_safe_mode_answers_with_the_held_command_and_recovery_waits_for_fresh_feasible_samples() -> None:
    core, cfg = _core(watchdog=True)
    wd = core.watchdog
    assert wd is not None
    dt = cfg.dt_s
    acted = core.step(0, X0, Q0, now_s=0.0, stamp_s=0.0)
    assert acted.kind is Kind.ACT
    wd.stale(dt, "deadline missed")
    safe = core.step(1, X0, Q0, now_s=2 * dt, stamp_s=2 * dt)
    assert safe.kind is Kind.SAFE and safe.u == acted.u and safe.active == "safe-hold"
    answers = [core.step(k, X0, Q0, now_s=k * dt, stamp_s=k * dt) for k in range(2, 2 + cfg.watchdog.recover_samples)]
    # |z1| = 0.4 > 0.5 L1 = 0.25: fresh samples, but not feasible enough to leave safe mode
    assert all(a.kind is Kind.SAFE for a in answers) and "0.5 L1" in answers[-1].reason
    near = (0.05, 0.5 * math.cos(0.0))  # on the reference: |z| small
    later = [core.step(k, near, (near[0], 0.0, near[1], 0.0), now_s=k * dt, stamp_s=k * dt)
             for k in range(20, 21 + cfg.watchdog.recover_samples)]
    assert later[-1].kind is Kind.ACT and any("the law acts again" in a.note for a in later)


LAG_S = 0.2  # sources.match_lag_s


def test_the_publisher_gate_opens_an_episode_per_spell_and_names_topic_and_count() -> None:
    gate = SourceCheck({"/controller/command": 1}, LAG_S)
    assert gate.check({"/controller/command": 1}, 0.0) is None
    reason = gate.check({"/controller/command": 2}, 1.0)
    assert reason is not None and "/controller/command has 2 publishers (expected 1)" in reason and gate.changed
    gate.check({"/controller/command": 2}, 2.0)
    assert not gate.changed and len(gate.episodes) == 1 and gate.episodes[0].last_s == 2.0
    assert gate.check({"/controller/command": 1}, 3.0) is None
    assert SourceCheck({"/t": 1}, LAG_S, enabled=False).check({"/t": 5}, 0.0) is None


def test_the_publisher_gate_withholds_messages_that_beat_their_match_for_a_bounded_spell() -> None:
    gate = SourceCheck({"/plant/state": 1, "/eso/estimate": 1}, LAG_S)
    counts = {"/plant/state": 0, "/eso/estimate": 1}
    # a state in hand at a state count of 0: its publisher exists, the count lags
    assert gate.matching(counts, ["/plant/state"], 0.0) and gate.matching(counts, ["/plant/state"], LAG_S)
    assert not gate.episodes and gate.withheld == 2
    # the same spell past LAG_S: no longer lag, check() opens the episode
    assert not gate.matching(counts, ["/plant/state"], 1.5 * LAG_S)
    assert gate.check(counts, 1.5 * LAG_S) is not None and len(gate.episodes) == 1
    # a new spell after a gap longer than LAG_S is lag again
    assert gate.matching(counts, ["/plant/state"], 10.0)
    # never lag: a count of 0 on a topic with no message in hand, a second publisher, a mix
    assert not gate.matching(counts, ["/eso/estimate"], 20.0)
    assert not gate.matching({"/plant/state": 2, "/eso/estimate": 1}, ["/plant/state"], 30.0)
    assert not gate.matching({"/plant/state": 0, "/eso/estimate": 2}, ["/plant/state", "/eso/estimate"], 40.0)
    assert not gate.matching({"/plant/state": 1, "/eso/estimate": 1}, ["/plant/state"], 50.0)
    assert not SourceCheck({"/t": 1}, LAG_S, enabled=False).matching({"/t": 0}, ["/t"], 0.0)
    # sources.match_lag_s = 0: no spell is lag, the first such message opens the episode
    strict = SourceCheck({"/t": 1}, 0.0)
    assert not strict.matching({"/t": 0}, ["/t"], 0.0) and strict.check({"/t": 0}, 0.0) is not None


def test_a_stop_counts_only_from_the_configured_supervisor() -> None:
    assert stop_verdict(True, 1) == "honoured"
    assert stop_verdict(False, 1).startswith("ignored: no supervisor")
    assert stop_verdict(True, 2).startswith("ignored: supervisor/stop has 2 publishers")


def test_the_sequence_audit_counts_missing_and_repeated_numbers_in_bounded_memory() -> None:
    audit = SequenceAudit()
    for seq in (*range(0, 1000), 1001, 1003, 1002, 5, 1001):
        audit.add(seq)
    assert (audit.published, audit.received, audit.missing, audit.duplicates) == (1004, 1003, 1, 2)
    assert audit.prefix == 1000 and audit.ahead == {1001, 1002, 1003}  # 0..999 cost one integer
