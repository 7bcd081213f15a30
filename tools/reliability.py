"""Regenerate docs/reliability.md from the reliability tests (``bin/sccdc-reliability``).

Runs the tests that carry the stack's promises with ``-s`` and collects the figure line
each prints, so the document always shows the last run's numbers.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# (promise, test selector, pattern of the line with its figure, how it is tested)
PROMISES = [
    ("Input gate: malformed, non-finite, out-of-range, reordered, repeated or backwards-stamped "
     "messages never reach the math, are counted and reported on /diagnostics",
     "tests/test_ros.py::test_hostile_messages_are_rejected_counted_and_never_reach_the_command",
     r"^(hostile .*|commands published.*)$",
     "1000 messages per class, 10 classes, into the controller's state and estimate inputs"),
    ("Every parameter refuses out-of-range, NaN, inf, wrong-type and read-only changes, from YAML "
     "and at runtime, and the node's state is unchanged",
     "tests/test_ros.py::test_every_parameter_refuses_abuse_at_runtime_and_from_yaml",
     r"^(runtime parameter abuse.*|YAML parameter abuse.*)$",
     "every declared parameter x {below, above, NaN, ±inf, wrong type, read-only} through the "
     "SetParameters service, and through the start-up validation"),
    ("A corrupt bag gives a clear error naming the file; nothing crashes",
     "tests/test_ros.py::test_corrupt_bags_give_a_clear_error_naming_the_file_and_never_crash",
     r"^(example\d_\w+: \d+ corrupt bags.*)$",
     "truncated at 6 offsets, 6 levels of flipped bytes, missing/garbled/truncated metadata, "
     "missing data file; mcap and sqlite3"),
    ("The safety supervisor trips within one control period of a breach and stops the plant; no "
     "false trips in nominal runs",
     "tests/test_ros.py -k supervisor",
     r"^(supervisor: .*)$",
     "RFC on Example 1 (x2 leaves its bound at sample 27); SCCDC nominal run of 1000 periods"),
    ("A second publisher on an input topic (a forged source) is detected, reported, and not acted on",
     "tests/test_ros.py::test_forged_publisher_on_the_state_topic_is_detected_and_not_acted_on",
     r"^(forged publisher: .*)$",
     "a forger node publishes a state sample beside the true source"),
    ("A killed recorder loses at most the split being written; every closed split stays readable",
     "tests/test_ros.py -k killed",
     r"^(recorder SIGKILL .*)$",
     "SIGKILL at two moments of a run with 5 ms splits"),
    ("A diverging observer (innovation beyond eso.innovation_limit) is detected; the controller "
     "falls back to FLC (model compensation, no disturbance estimate) and raises an alarm",
     "tests/test_ros.py::test_diverging_observer_switches_the_controller_to_the_documented_fallback",
     r"^(observer health: .*)$",
     "an estimate with x_hat2 100 away from x2 fed to the controller after 20 healthy samples"),
    ("Recorded == published by sequence number",
     "tests/test_ros.py -k lockstep_over_ros",
     r"^(example\d/\w+ composed=\w+: .*)$",
     "the recorder's audit in every lockstep test run; the runner fails a run whose audit does not hold"),
]

PROMISES += [
    ("Watchdog: stale state or estimate (deadline and liveliness QoS, sample age) puts the controller "
     "in its safe mode (watchdog.safe_mode), reported at ERROR; it leaves safe mode only after fresh "
     "samples and a passed feasibility check",
     "tests/test_faults.py -m slow or not slow",
     r"^(fault .*)$",
     "Example 2 in real time at 200 Hz, three processes; a relay drops 1/5/20/50 % of the state samples "
     "or delays them by 1/2/5 periods for 1 s; the plant is frozen (SIGSTOP, 1 s) or killed. Watchdog "
     "limits of the test: deadline 5 periods, age 4 periods; safe mode zero (Example 2's)"),
    ("Two hosts: the loop runs across network namespaces with the result of one host, and a cut link "
     "trips the watchdog",
     "tests/test_two_hosts.py",
     r"^(two hosts, .*)$",
     "plant in one network namespace, ESO, controller (and recorder) in another, over a veth pair the "
     "test creates; lockstep compared with the offline simulator; real time with the link down for 1 s"),
]


def main() -> int:
    started = time.time()
    rows = []
    for promise, selector, pattern, how in PROMISES:
        path, _, rest = selector.partition(" -")
        option = {"k": "-k", "m": "-m"}.get(rest[:1], "")
        cmd = [sys.executable, "-m", "pytest", "-q", "-s", path, *([option, rest[2:]] if option else [])]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)  # noqa: S603 - our tests
        # pytest -s puts its progress dots in front of a test's first printed line
        lines_out = [line.strip().lstrip(".") for line in proc.stdout.splitlines()]
        figures = [m.group(1) for line in lines_out if (m := re.match(pattern, line))]
        verdict = "passed" if proc.returncode == 0 else f"FAILED (pytest exit {proc.returncode})"
        rows.append((promise, how, selector, figures, verdict))
        print(f"{verdict}: {selector}", file=sys.stderr)
    lines = [
        "# Reliability: what the stack promises, how each promise is tested, the last figures",
        "",
        f"Generated by `bin/sccdc-reliability` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} "
        f"({time.time() - started:.0f} s, the project's 2-vCPU VM). Each test also runs in `bin/test`.",
        "",
    ]
    for promise, how, selector, figures, verdict in rows:
        lines += [f"## {promise}", "", f"- test: `{selector}` — {verdict}", f"- how: {how}", "- figures:"]
        lines += [f"  - {f}" for f in figures] or ["  - (none printed)"]
        lines.append("")
    lines += [
        "## Isolation",
        "",
        "- The stack runs with `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` and, unless a `ROS_DOMAIN_ID` is "
        "chosen, a domain of its own per `sccdc run`.",
        "- SROS2 is not available in these wheels: with `ROS_SECURITY_ENABLE=true`, `sccdc run` refuses to "
        "start with a clear message (`test_recorder_refuses_to_overwrite_and_security_request_is_refused`).",
        "",
        "## Known limits",
        "",
        "- The watchdog runs in real time only: in lockstep the plant waits for the command, so there is no "
        "stale state (the plant re-sends after `lockstep.retry_s`).",
        "- The age check compares the plant's wall-clock stamp with the controller's clock: across real "
        "hosts it needs synchronized clocks (chrony/PTP), or `watchdog.max_age_periods: 0`.",
        "- `hold` keeps driving a plant that is not at rest: on Example 2, 1 s of a held input from steady "
        "tracking took |x1| to 1.63 k_c1 (u = 0: 0.15; `pytest -s tests/test_simulate.py -k holding`), "
        "so Example 2 ships `safe_mode: zero` (its motor coasts).",
        "- Over a cut link the controller's safe command cannot reach the plant: with `safe_mode: zero` the "
        "real-time plant applies u = 0 itself once commands stop for `watchdog.deadline_periods` (a drive's "
        "command timeout); with `hold` it keeps the last command.",
        "- rclpy 7.1.6's EventsExecutor now and then fails to hand a callback its argument "
        "(`Unable to convert call argument '0'`); the nodes log it at ERROR, count it and keep running, "
        "and exit with code 4 (it ended the ESO process before).",
        "",
    ]
    (ROOT / "docs" / "reliability.md").write_text("\n".join(lines), encoding="utf-8")
    print("docs/reliability.md written", file=sys.stderr)
    return 0 if all(r[4] == "passed" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
