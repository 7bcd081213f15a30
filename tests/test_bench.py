"""The benchmark scripts that hook into the stack's source still find what they hook into."""

from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from sccdc_controller.core.errors import RunError

ROOT = Path(__file__).resolve().parents[1]


def test_the_real_time_trace_finds_every_line_it_hooks_into_and_its_copy_still_compiles(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import trace_rt
    finally:
        sys.path.remove(str(ROOT / "bench"))
    for rel, *_ in trace_rt.PATCHES:
        dest = tmp_path / trace_rt.SRC / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / trace_rt.SRC / rel, dest)
    trace_rt.patch(tmp_path)  # SystemExit, naming the line, where one is gone
    for rel, role, *_ in trace_rt.PATCHES:
        text = (tmp_path / trace_rt.SRC / rel).read_text()
        compile(text, rel, "exec")
        assert f"_dump('{role}', " in text


def test_the_trace_finds_a_late_sample_its_slowest_stage_and_the_collection_that_overlapped_it(
        tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import trace_rt
    finally:
        sys.path.remove(str(ROOT / "bench"))
    period, us = 1_000_000, 1_000
    # 1 kHz, each stage 10 us; sample 500's ESO callback 1.2 ms after its state (a collection of
    # generation 2 in the control process then), so its command comes after the tick of 501
    blocks: dict[str, bytearray] = {"plant": bytearray(), "eso": bytearray()}
    for k in range(1, 1000):
        tick = k * period
        extra = 1200 * us if k == 500 else 0
        stamps = {0: tick, 1: tick + 10 * us, 2: tick + 20 * us, 10: tick + 30 * us + extra,
                  11: tick + 40 * us + extra, 12: tick + 50 * us + extra, 13: tick + 60 * us + extra,
                  3: tick + 70 * us + extra}
        for point, t_ns in stamps.items():
            blocks["plant" if point < 10 else "eso"].extend(trace_rt.RECORD.pack(point, t_ns, k))
    blocks["eso"].extend(trace_rt.RECORD.pack(trace_rt.GC_POINT + 2, 500 * period + 25 * us, 1150 * us))
    blocks["eso"].extend(trace_rt.RECORD.pack(trace_rt.GC_POINT, 700 * period + 900 * us, 20 * us))  # no sample's
    for role, data in blocks.items():
        (tmp_path / f"{role}_1.bin").write_bytes(bytes(data))
    at, gcs = trace_rt.read_traces(tmp_path)
    late = trace_rt.late_samples(at, gcs)
    assert late["late"] == 1 and late["with_a_collection"] == 1
    first = late["first"][0]
    assert first["sample"] == 500 and first["late_us"] == 270.0  # 1 270 us after its tick, 1 000 after 501's
    assert first["slowest"] == "state publish returns -> ESO callback"
    assert first["collections"] == [{"process": "eso", "generation": 2, "us": 1150.0}]
    assert late["collections"]["runs"] == 2 and late["collections"]["over_0.1ms"] == 1


def _start_stall() -> Any:
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import start_stall
    finally:
        sys.path.remove(str(ROOT / "bench"))
    return start_stall


def _watched(main_script: str, peer_script: str, stall_s: float) -> RunError:
    """What the runner's watch of a running stack raises for these two stand-in processes."""
    from sccdc_controller import runner
    from sccdc_controller.core.errors import RunError

    group = runner.ProcessGroup(quiet=True)
    env = dict(os.environ)
    main = group.start("main", [sys.executable, "-c", main_script], env)
    group.start("peer", [sys.executable, "-c", peer_script], env)
    try:
        with pytest.raises(RunError) as caught:
            runner._wait_for(main, group, time.monotonic(), duration_s=1.0, dt_s=1e-3, stall_s=stall_s)
    finally:
        group.stop(grace_s=1.0)
    return caught.value


_SILENT = "import time; time.sleep(60)"


@pytest.mark.parametrize(("progress_t", "kind"), [(0.0, "never started"), (0.25, "stopped mid-run")])
def test_a_stalled_run_says_the_sim_time_it_stopped_at_and_the_stall_tool_tells_its_kind_by_type(
        progress_t: float, kind: str) -> None:
    from sccdc_controller.core.errors import RunStalledError

    # 3 s: well past a loaded machine's interpreter start, so the stall comes after the progress line
    exc = _watched(f"import time; print('SCCDC_PROGRESS {progress_t}', flush=True); time.sleep(60)", _SILENT, 3.0)
    assert isinstance(exc, RunStalledError)
    assert exc.t_s == progress_t and f"at t = {progress_t:g} s" in str(exc)
    assert _start_stall().failure_kind(exc) == kind


def test_a_peer_that_exits_is_a_failure_of_another_kind_than_a_stall() -> None:
    from sccdc_controller.core.errors import RunError, RunStalledError

    exc = _watched(_SILENT, "raise SystemExit(7)", 30.0)  # the exit, seen within 0.1 s, long before a stall
    assert isinstance(exc, RunError) and not isinstance(exc, RunStalledError)
    assert "peer exited with code 7" in str(exc)
    assert _start_stall().failure_kind(exc) == "failed otherwise"


def test_every_bench_script_runs_its_main_under_the_exit_code_contract() -> None:
    import ast

    for script in sorted((ROOT / "bench").glob("*.py")):
        tree = ast.parse(script.read_text())
        entry = [node for node in tree.body if isinstance(node, ast.If)
                 and ast.unparse(node.test) == "__name__ == '__main__'"]
        if not entry:
            continue  # a module the others import, with no command of its own
        assert ast.unparse(entry[0].body[-1]) == f"raise SystemExit(guarded('bench/{script.name}', main))", script.name


def test_a_bench_script_stopped_by_sigterm_exits_143_without_a_traceback() -> None:
    import signal
    import subprocess

    # one probe at the normal scheduler for 3 s: long enough to be signalled mid-run, short enough
    # that its child (not signalled) ends on its own
    proc = subprocess.Popen([sys.executable, str(ROOT / "bench" / "rt_probe.py"), "--cycles", "3000",
                             "--priority", "0", "--cpus", str(min(os.sched_getaffinity(0)))],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)  # past the interpreter's start and the handler's installation
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM, (out, err)
    assert "Traceback" not in err and "interrupted (SIGTERM)" in err


def test_the_main_job_bench_refuses_a_layout_sccdc_run_would_refuse_before_any_ring() -> None:
    import subprocess

    for bad in ("recorder", "recorder,planet", "eso,eso"):
        proc = subprocess.run([sys.executable, str(ROOT / "bench" / "main_job.py"), "--compose", bad],
                              capture_output=True, text=True, timeout=60, check=False)
        assert proc.returncode == 2, (bad, proc.stderr)
        assert f"--compose {bad}: expected two or more distinct nodes of" in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr and "ring" not in proc.stdout


def test_the_trace_finds_the_phase_a_recurring_delay_lengthens_among_random_stalls() -> None:
    import random

    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import trace_rt
    finally:
        sys.path.remove(str(ROOT / "bench"))
    # 30 000 samples of a 300 us path; every 3 000th (phase 933) 700 us longer, as an announcement
    # made them; 30 stalls of 3 ms anywhere, longer than any of those; and a burst of 20 samples
    # of 25 ms, as the host gave a trace on 2026-12-23, which tops any phase's mean
    rng = random.Random(7)
    stalls = set(rng.sample(range(101, 30_000), 30))
    burst = set(range(20_100, 20_120))
    at: dict[int, dict[int, int]] = {}
    for k in range(30_000):
        path_ns = (300_000 + (700_000 if k % 3000 == 933 else 0) + (3_000_000 if k in stalls else 0)
                   + (25_000_000 if k in burst else 0))
        at[k] = {0: 0, 1: 10_000, 2: 20_000, 10: 30_000, 11: 40_000, 12: 50_000, 13: 60_000, 3: 10_000 + path_ns}
    got, = trace_rt.recurring(at, (3000,))
    assert got["median_path_us"] == 300.0
    top = got["phases"][0]
    # ten samples of 1 000 us, a stall on at most a few of them: the phase's median is 1 000 us
    assert (top["phase"], top["samples"], top["median_path_us"]) == (933, 10, 1000.0)
    assert sum(1 for k in stalls | burst if k % 3000 == 933) < 5
    # all of it in the last stage, the command's way to the plant (the others are 10 us everywhere)
    assert top["most_over_its_median"] == {"stage": "command publish returns -> plant callback",
                                           "over_its_median_us": 700.0}
    # the burst's phases come next: one sample of 25 ms among ten moves a median no more than a stall does
    assert all(p["median_path_us"] == 300.0 for p in got["phases"][1:])
    assert trace_rt.recurring({}, (3000,)) == [{"period": 3000, "samples": 0}]


def test_a_reported_ratio_never_rounds_onto_the_other_side_of_its_target() -> None:
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import perf_report
    finally:
        sys.path.remove(str(ROOT / "bench"))
    assert perf_report._x(0.7958, 0.8) == "0.796x"  # two decimals would print 0.80x beside "missed"
    assert perf_report._x(0.79996, 0.8) == "0.79996x"
    assert perf_report._x(0.77, 0.8) == "0.77x" and perf_report._x(0.8, 0.8) == "0.80x"
    assert perf_report._x(1.8049, 1.8) == "1.80x"  # above stays above: 1.80 >= 1.8
    for ratio, target in ((0.7951, 0.8), (0.79949, 0.8), (0.7999999, 0.8), (1.7951, 1.8), (0.4996, 0.5)):
        shown = float(perf_report._x(ratio, target).rstrip("x"))
        assert (shown >= target) == (ratio >= target), (ratio, shown)
