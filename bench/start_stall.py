"""How often a pinned real-time run never starts, and the threads of its processes when it does not (not a test).

Run: ``python bench/start_stall.py --runs 100`` (after ``. bin/env.sh``; about 10 s a run).
Each run is the perf suite's 1 kHz row, short: Example 2, plant | ESO+controller |
recorder, pinned, SCHED_FIFO 50, CPUs polling (``bench/perf.py``'s ``PINNED``), for
``--duration-s``, after ``--idle-s`` with nothing running. A run that shows no progress
for ``--stall-s`` is a stall: "never started" at t = 0, else "stopped mid-run" (one that
fails another way, a node that exits, is "failed otherwise"). Before the runner stops
it, a watcher thread takes a snapshot of every thread of the run's processes from
``/proc`` twice, one second apart: name, state, scheduling policy and priority, CPU time
used in between, kernel wait channel. A thread that keeps running at SCHED_FIFO while the others wait is the one to
look at. With ``--backtraces DIR`` (needs ``gdb`` on PATH) it then also writes each process's
native backtraces, every thread's, to ``DIR/run<N>-<pid>.txt``: which call the busy thread
is in. Prints a line per run and, at the end, one JSON document (``--json`` writes it too).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perf import PINNED
from rt_probe import bounded, json_file

from sccdc_controller.app import Interrupted, guarded, signals_raise
from sccdc_controller.core.errors import RunError, RunInterruptedError, RunStalledError, SccdcError

ROOT = Path(__file__).resolve().parents[1]
_POLICY = {0: "OTHER", 1: "FIFO", 2: "RR", 3: "BATCH", 5: "IDLE"}


def _children() -> list[int]:
    """This process's child processes (the run's nodes: the runner starts them)."""
    me, out = os.getpid(), []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == me:
                out.append(int(entry))
    return out


def _threads(pid: int) -> dict[int, dict[str, Any]]:
    rows: dict[int, dict[str, Any]] = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        base = f"/proc/{pid}/task/{tid}"
        try:
            fields = Path(f"{base}/stat").read_text().rsplit(")", 1)[1].split()
            rows[int(tid)] = {"name": Path(f"{base}/comm").read_text().strip(), "state": fields[0],
                              "cpu_ticks": int(fields[11]) + int(fields[12]), "cpu": int(fields[36]),
                              "rt_priority": int(fields[37]), "policy": _POLICY.get(int(fields[38]), fields[38]),
                              "wchan": Path(f"{base}/wchan").read_text().strip()}
        except OSError:
            continue  # a thread that ended meanwhile
    return rows


def snapshot() -> dict[str, list[dict[str, Any]]]:
    """Every thread of every child process, its CPU time over one second."""
    pids = _children()
    first = {pid: _threads(pid) for pid in pids if os.path.isdir(f"/proc/{pid}")}
    time.sleep(1.0)
    out: dict[str, list[dict[str, Any]]] = {}
    for pid, before in first.items():
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        name = " ".join(Path(c.decode()).name if i == 0 else c.decode() for i, c in enumerate(cmd[:4]))
        out[f"{pid} {name}"] = [{"tid": tid, **row, "cpu_ticks_in_1s": row["cpu_ticks"] - before[tid]["cpu_ticks"]}
                                for tid, row in _threads(pid).items() if tid in before]
    return out


def backtraces(folder: Path, run: int) -> list[str]:
    """Every child process's native backtraces, all threads, one file each (gdb, batch mode, in parallel)."""
    gdbs = []
    # CPython's gdb extension (py-bt: the Python stack of each thread), beside the interpreter
    py_gdb = Path(os.path.realpath(sys.executable) + "-gdb.py")
    load = ["-iex", f"add-auto-load-safe-path {py_gdb}"] if py_gdb.is_file() else []
    for pid in _children():
        out = folder / f"run{run}-{pid}.txt"
        with out.open("w") as f:  # gdb stops the process while it reads it, briefly
            gdbs.append((out, subprocess.Popen(["gdb", "-p", str(pid), "-batch", "-nx", *load, "-ex", "info threads",
                                                "-ex", "thread apply all bt", "-ex", "thread apply all py-bt"],
                                               stdout=f, stderr=subprocess.STDOUT)))
    for out, gdb in gdbs:
        try:
            gdb.wait(timeout=60)  # bounds a gdb that cannot attach
        except subprocess.TimeoutExpired:
            gdb.kill()
            gdb.wait()
            with out.open("a") as f:
                f.write("start_stall: gdb did not finish in 60 s; killed\n")
    return [str(out) for out, _ in gdbs]


def failure_kind(exc: RunError) -> str:
    """What a failed run was: a stall says the sim time it had reached when it stopped."""
    if isinstance(exc, RunStalledError):
        return "never started" if exc.t_s == 0.0 else "stopped mid-run"
    return "failed otherwise"  # a node that exited, for one


def one_run(duration_s: float, stall_s: float, watch_after_s: float, traces: Path | None = None,
            run: int = 0) -> dict[str, Any]:
    from sccdc_controller import runner

    seen: dict[str, Any] = {}
    files: list[str] = []
    done = threading.Event()

    def watch() -> None:
        if not done.wait(watch_after_s):
            seen.update(snapshot())
            if traces is not None:
                files.extend(backtraces(traces, run))

    watcher = threading.Thread(target=watch, daemon=True)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        sets = ["timing.mode=realtime", "dt_s=0.001", "plant.x0=[0.0,1.5708,0.0]", *PINNED]
        watcher.start()
        try:
            runner.run_stack(str(ROOT / "config" / "example2.yaml"), "sccdc", duration_s, 1e-3, Path(tmp) / "bag",
                             sets, composed=False, quiet=True, stall_s=stall_s, compose=("eso", "controller"))
            result: dict[str, Any] = {"started": True}
        except RunInterruptedError:
            raise  # a signal to this tool, not a run that failed to start
        except RunError as exc:
            result = {"started": False, "reason": str(exc), "kind": failure_kind(exc)}
        finally:
            done.set()
            watcher.join()
    result["wall_s"] = round(time.monotonic() - t0, 2)
    if not result["started"]:
        result["threads"] = seen
        if files:
            result["backtraces"] = files
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=bounded(int, 1, 100_000), default=100)
    ap.add_argument("--duration-s", type=bounded(float, 0.1, 3600.0), default=2.0)
    ap.add_argument("--idle-s", type=bounded(float, 0.0, 3600.0), default=5.0,
                    help="nothing running before each run (both stalls of 2026-12-19 followed an idle spell)")
    ap.add_argument("--stall-s", type=bounded(float, 5.0, 3600.0), default=30.0)
    ap.add_argument("--json", type=json_file, help="also write the summary here (checked before an hour of runs)")
    ap.add_argument("--backtraces", type=Path, metavar="DIR",
                    help="on a stall, write every process's native backtraces here (needs gdb)")
    args = ap.parse_args()
    if args.backtraces and not (args.backtraces.is_dir() and os.access(args.backtraces, os.W_OK)):
        ap.error(f"--backtraces {args.backtraces}: expected a writable folder")
    if args.backtraces and not shutil.which("gdb"):
        ap.error("--backtraces needs gdb on PATH; it is not")
    # the snapshot is taken well after a run should have ended, well before the runner gives up;
    # gdb's look follows it, inside the runner's stall_s (at least 5 s after the snapshot's start)
    watch_after_s = args.duration_s + min(10.0, args.stall_s / 2)
    runs: list[dict[str, Any]] = []
    signalled = 0
    try:
        with signals_raise():  # between runs too: the runner takes SIGTERM and SIGHUP only during one
            for i in range(args.runs):
                time.sleep(args.idle_s)
                r = one_run(args.duration_s, args.stall_s, watch_after_s, args.backtraces, i + 1)
                runs.append(r)
                print(f"run {i + 1}/{args.runs}: {'ran' if r['started'] else r['kind'].upper()}, {r['wall_s']:.1f} s",
                      flush=True)
                if not r["started"]:
                    print(r["reason"], flush=True)
                    for proc, threads in r["threads"].items():
                        print(f"  {proc}", flush=True)
                        for t in threads:
                            print(f"    {t['tid']} {t['name']:<16} {t['state']} {t['policy']} {t['rt_priority']:>2} "
                                  f"cpu {t['cpu']} +{t['cpu_ticks_in_1s']} ticks/s wchan {t['wchan']}", flush=True)
                    for f in r.get("backtraces", []):
                        print(f"  backtraces: {f}", flush=True)
    except KeyboardInterrupt:
        signalled = 128 + 2
    except Interrupted as exc:  # while idle between runs
        signalled = 128 + exc.signum
    except RunInterruptedError as exc:  # the runner stopped the run's processes; the exit code names the signal
        signalled = exc.exit_code
    except SccdcError as exc:  # a run that could not start at all (SCHED_FIFO not permitted: exit 2)
        print(f"start_stall: {exc.label}: {exc}", file=sys.stderr)
        return exc.exit_code
    kinds = [r["kind"] for r in runs if not r["started"]]
    summary = {"runs": len(runs), "failed": len(kinds), **{k: kinds.count(k) for k in sorted(set(kinds))},
               "duration_s": args.duration_s, "idle_s": args.idle_s, "stall_s": args.stall_s,
               "when_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
               "failures": [r for r in runs if not r["started"]]}
    text = json.dumps(summary, indent=1)
    print(text)
    if args.json:
        try:
            args.json.write_text(text + "\n")
        except OSError as exc:
            print(f"start_stall: --json {args.json}: {exc} (the summary is above)", file=sys.stderr)
            return 2
    if signalled:
        print("interrupted; the summary covers the runs so far", file=sys.stderr)
        return signalled
    return 1 if kinds or not runs else 0  # a run that failed, in any way, is a bad result


if __name__ == "__main__":
    raise SystemExit(guarded("bench/start_stall.py", main))
