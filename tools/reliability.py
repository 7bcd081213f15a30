"""Regenerate docs/reliability.md from the reliability tests (``bin/sccdc-reliability``).

Runs the tests that carry the stack's promises with ``$SCCDC_FIGURES`` set; each test
records its figures there through the ``figure`` fixture (tests/conftest.py) as JSON lines.
The document lists every promise with its test, its verdict and its figures; a promise
whose tests recorded no figure fails the run (exit 1), as does a failing test.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# (promise, pytest selector, figure-key prefixes, how it is tested)
PROMISES = [
    ("Hostile input: no command and no node runs code from the working folder; a bag's type names are never "
     "imported",
     "tests/test_hostile.py -k working_folder or imports_no_module",
     ("working_folder",),
     "every bin/ script and node executable started in a folder of shadowing modules (yaml.py, rclpy.py, "
     "numpy.py, json.py, ...); bags naming pwnmod/msg/PlantState and this/msg/X replayed"),
    ("Hostile input: every command keeps the exit-code contract (0/1/2/3/128+N, never a raw traceback) on "
     "hostile configs, expressions, YAML, paths, bags and arguments",
     "tests/test_hostile.py",
     ("yaml_", "expression_", "report_edit_", "battery_"),
     "YAML alias bombs, recursion, depth and duplicate keys (our reader and in front of a node's); constant "
     "folding of undefined expressions, 401-digit literals, 3000-term sums; binary, latin-1, UTF-16 and "
     "oversized configs; output paths; step budget; sweep and replay bounds; edited bags and run.json; "
     "hypothesis: random expression text and trees, random YAML documents and values, random byte corruption of "
     "bags"),
    ("Input gate: malformed, non-finite, out-of-range, reordered, repeated or backwards-stamped messages never "
     "reach the math, are counted and reported on diagnostics",
     "tests/test_ros.py::test_hostile_messages_are_rejected_counted_and_never_reach_the_command",
     ("hostile_",),
     "1000 messages per class, 10 classes, into the controller's state and estimate inputs"),
    ("Every parameter refuses out-of-range, NaN, inf, wrong-type and read-only changes, from YAML and at runtime, "
     "and the node's state is unchanged",
     "tests/test_ros.py::test_every_parameter_refuses_abuse_at_runtime_and_from_yaml",
     ("parameter_abuse",),
     "every declared parameter x {below, above, NaN, ±inf, wrong type, read-only} through the SetParameters "
     "service, and through the start-up validation"),
    ("A corrupt bag gives a clear error naming the file; nothing crashes",
     "tests/test_ros.py::test_corrupt_bags_give_a_clear_error_naming_the_file_and_never_crash",
     ("corrupt_bags",),
     "truncated at 6 offsets, 6 levels of flipped bytes, missing/garbled/truncated metadata, missing data file; "
     "mcap and sqlite3"),
    ("Untrusted sources: a second publisher on any node's input (state, estimate, command) is detected, reported "
     "at ERROR and not acted on; the plant applies the safe command; sccdc run exits 1 saying why",
     "tests/test_ros.py -k forged",
     ("forged_",),
     "a forger node publishes a state sample beside the true source; a forger answers every state with a "
     "command of its own during a whole run; a forger in another process publishes from its first moment until "
     "it leaves, beside the true source of a gated subscription"),
    ("Stops: a stop on supervisor/stop is honoured only from the configured supervisor; any stop makes sccdc run "
     "exit 1 with the reason; a stop from elsewhere is an ERROR",
     "tests/test_ros.py -k stop",
     ("stop_",),
     "a String on supervisor/stop with no supervisor configured; the supervisor tripping on a breach"),
    ("The safety supervisor trips within one control period of a breach and stops the plant; no false trips in "
     "nominal runs",
     "tests/test_ros.py -k supervisor",
     ("supervisor_",),
     "RFC on Example 1 (x2 leaves its bound); SCCDC nominal run of 1000 periods"),
    ("A killed recorder loses at most the split being written; every closed split stays readable",
     "tests/test_ros.py -k killed",
     ("recorder_kill",),
     "SIGKILL at two moments of a run with 5 ms splits"),
    ("A diverging observer (innovation beyond eso.innovation_limit) is detected; the controller falls back to FLC "
     "(model compensation, no disturbance estimate) and raises an alarm",
     "tests/test_ros.py::test_diverging_observer_switches_the_controller_to_the_documented_fallback",
     ("observer_health",),
     "an estimate with x_hat2 100 away from x2 fed to the controller after 20 healthy samples"),
    ("Recorded == published by sequence number; the ROS loop equals the offline simulator to the bit",
     "tests/test_ros.py -k lockstep_over_ros",
     ("lockstep_",),
     "the recorder's audit in every lockstep test run; the runner fails a run whose audit does not hold"),
    ("Watchdog: stale state or estimate (deadline and liveliness QoS, sample age) puts the controller in its safe "
     "mode (watchdog.safe_mode), reported at ERROR; it leaves safe mode only after fresh samples and a passed "
     "feasibility check",
     "tests/test_faults.py -m slow or not slow",
     ("fault_",),
     "Example 2 in real time at 200 Hz, three processes; a relay drops 1/5/20/50 % of the state samples or delays "
     "them by 1/2/5 periods for 1 s; the plant is frozen (SIGSTOP, 1 s) or killed. Watchdog limits of the test: "
     "deadline 5 periods, age 4 periods; safe mode zero (Example 2's)"),
    ("Two hosts: the loop runs across network namespaces with the result of one host, and a cut link trips the "
     "watchdog",
     "tests/test_two_hosts.py",
     ("two_hosts_",),
     "plant in one network namespace, ESO, controller (and recorder) in another, over a veth pair the test "
     "creates; lockstep compared with the offline simulator; real time with the link down for 1 s"),
]

KNOWN_LIMITS = [
    "The watchdog runs in real time only: in lockstep the plant waits for the command, so there is no stale state "
    "(the plant re-sends after `lockstep.retry_s`).",
    "The age check compares the plant's wall-clock stamp with the controller's clock: across real hosts it needs "
    "synchronized clocks (chrony/PTP), or `watchdog.max_age_periods: 0`.",
    "`hold` keeps driving a plant that is not at rest: on Example 2, 1 s of a held input from steady tracking took "
    "|x1| to 1.63 k_c1 (u = 0: 0.15; `pytest -s tests/test_simulate.py -k holding`), so Example 2 ships "
    "`safe_mode: zero` (its motor coasts).",
    "Over a cut link the controller's safe command cannot reach the plant: with `safe_mode: zero` the real-time "
    "plant applies u = 0 itself once commands stop for `watchdog.deadline_periods` (a drive's command timeout); "
    "with `hold` it keeps the last command.",
    "An unexpected stop (no supervisor configured, or a second publisher on supervisor/stop) is **not honoured**: "
    "stopping is the safe direction for one plant, but without authentication (no SROS2 in these wheels) anyone "
    "could then end every run; the stop is reported at ERROR by the plant, the controller and the recorder "
    "(`recording.json`: `stops`, with the verdict), and `sccdc run` exits 1 naming it. Reporting success is never "
    "what happens.",
    "A forged source is detected by publisher count, which needs the forger to be a DDS participant of the same "
    "domain; a process that impersonates the true publisher's endpoint (not possible from rclpy) would need SROS2.",
    "rclpy 7.1.6's EventsExecutor now and then fails to hand a callback its argument (`Unable to convert call "
    "argument '0'`); the nodes log it at ERROR, count it, save the traceback and keep running, and exit with "
    "code 3.",
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "reliability.md"), help="the document to write")
    args = ap.parse_args()
    started = time.time()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for promise, selector, prefixes, how in PROMISES:
            figures_path = Path(tmp) / f"figures-{len(rows)}.jsonl"
            path, _, rest = selector.partition(" -")
            option = {"k": "-k", "m": "-m"}.get(rest[:1], "")
            cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", path,
                   *([option, rest[2:]] if option else [])]
            env = dict(os.environ, SCCDC_FIGURES=str(figures_path))
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False, env=env)  # noqa: S603
            figures = [json.loads(line) for line in figures_path.read_text().splitlines()] \
                if figures_path.exists() else []
            mine = [f for f in figures if f["key"].startswith(prefixes)]
            if proc.returncode != 0:
                verdict = f"FAILED (pytest exit {proc.returncode})"
            elif not mine:
                verdict = "FAILED (the tests recorded no figure for this promise)"
            else:
                verdict = "passed"
            rows.append((promise, how, selector, mine, verdict))
            print(f"{verdict}: {selector} ({len(mine)} figures)", file=sys.stderr)
    lines = [
        "# Reliability: what the stack promises, how each promise is tested, the last figures",
        "",
        f"Generated by `bin/sccdc-reliability` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} "
        f"({time.time() - started:.0f} s, the project's 2-vCPU VM) from the figures the tests record "
        "(`figure` fixture, tests/conftest.py). Each test also runs in `bin/test`.",
        "",
    ]
    for promise, how, selector, figures, verdict in rows:
        lines += [f"## {promise}", "", f"- test: `{selector}` — {verdict}", f"- how: {how}", "- figures:"]
        lines += [f"  - {f['text']}" for f in figures] or ["  - (none recorded)"]
        lines.append("")
    lines += ["## Isolation", "",
              "- The stack runs with `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` and, unless a `ROS_DOMAIN_ID` is "
              "chosen, a domain of its own per `sccdc run`.",
              "- SROS2 is not available in these wheels: with `ROS_SECURITY_ENABLE=true`, `sccdc run` refuses to "
              "start (exit 2) with a clear message "
              "(`test_recorder_refuses_to_overwrite_and_security_request_is_refused`).",
              "", "## Known limits, and the choices made", ""]
    lines += [f"- {text}" for text in KNOWN_LIMITS]
    lines.append("")
    Path(args.out).write_text("\n".join(lines), encoding="utf-8")
    print(f"{args.out} written", file=sys.stderr)
    return 0 if all(r[4] == "passed" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
