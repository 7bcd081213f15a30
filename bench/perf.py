"""The performance suite: us side by side with the peers and the limits (not a test).

Run: ``bin/sccdc-perf`` (a few minutes; writes ``docs/performance.md`` and
``docs/performance.json``). Every comparison is a ratio measured in the same run:

1. per-step cost of the ESO and of SCCDC, n = 2..6, with the Python and the native (C)
   backend, against the same law lambdified by sympy without common-subexpression
   elimination, and against one bare Python call with the same arguments (the floor);
2. derivation of SCCDC, n = 2..6: one-off time and peak memory, cached load time;
3. offline simulation, Examples 1 and 2: controller steps per second against
   ``scipy.integrate.solve_ivp`` driving the same sampled-data loop, and the direct-call
   floor (plant, ESO and law replaced by trivial functions);
4. ROS lockstep loop: ``bench/ros_bench.py`` (raw rings vs the loop, both executors);
5. real time at 1 kHz and 500 Hz (the target rows with the law compiled, ``controller.backend:
   native``; the Python law beside them): period jitter, state-to-command latency and missed
   deadlines, from the recorded bag; and the machine's own floor under them, a
   cyclictest-like probe with nothing of the stack (``bench/rt_probe.py``);
6. sweep scaling: M = 1, 10, 100, 1000 runs of Example 1 with 1 and 2 workers;
7. a cProfile of the composed loop: what bounds the ROS loop.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "ros2_ws" / "src" / "sccdc_controller"))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from core_bench import floor_fn, per_call_ns  # noqa: E402

from sccdc_controller.app import guarded  # noqa: E402
from sccdc_controller.core import config as cfgmod  # noqa: E402
from sccdc_controller.core.eso import build_eso  # noqa: E402
from sccdc_controller.core.laws import derive_cached  # noqa: E402
from sccdc_controller.core.model import build_plant  # noqa: E402
from sccdc_controller.core.simulate import build_loop, simulate  # noqa: E402
from sccdc_controller.examples import chain_params, make_config  # noqa: E402

#: lambdify prints the expression as a tree; beyond this many tree nodes it is not tried
TREE_LIMIT = 200_000


def tree_size(graph: Any, root: int) -> int:
    """Nodes of the expression written out as a tree (what a printer without CSE emits)."""
    size: dict[int, int] = {}
    for nid in graph._topo([root]):
        size[nid] = 1 + sum(size[a] for a in graph.nodes[nid].args)
    return size[root]


def to_sympy(graph: Any, root: int) -> Any:
    import sympy

    funcs = {"sin": sympy.sin, "cos": sympy.cos, "tan": sympy.tan, "exp": sympy.exp, "log": sympy.log,
             "sqrt": sympy.sqrt, "tanh": sympy.tanh, "atan": sympy.atan, "abs": sympy.Abs, "sign": sympy.sign}
    val: dict[int, Any] = {}
    for nid in graph._topo([root]):
        nd = graph.nodes[nid]
        a = [val[i] for i in nd.args]
        if nd.op == "const":
            val[nid] = sympy.Float(nd.value)
        elif nd.op == "var":
            val[nid] = sympy.Symbol(nd.name)
        elif nd.op == "add":
            val[nid] = a[0] + a[1]
        elif nd.op == "mul":
            val[nid] = a[0] * a[1]
        elif nd.op == "div":
            val[nid] = a[0] / a[1]
        elif nd.op == "powc":
            val[nid] = a[0] ** sympy.Float(nd.value)
        else:
            val[nid] = funcs[nd.op](a[0])
    return val[root]


def per_step(orders: range) -> list[dict[str, Any]]:
    import sympy

    rows = []
    print("1. per-step cost (ns per call, median of 5 x 20000 calls)")
    # a fresh cache: the C compile time below is the cold one
    os.environ["SCCDC_CACHE_DIR"] = tempfile.mkdtemp(prefix="sccdc-perf-")
    for n in orders:
        # equal, wide barriers: the point is the cost per call at a state inside them (with the
        # suite's L1 = 0.8 the coupling term's D_i / D_{i-1} puts z3 beyond L3 at x(0) for n >= 3)
        cfg = make_config(chain_params(n, **{"sccdc.L": [1e4] * n, "sccdc.b": [1e-5] * n}))
        loop = build_loop(cfg, "sccdc")
        d = loop.law.derivation
        x, q, p = loop.x0, loop.q0, loop.law.params
        law_args = ((0.1,), x, q, p)
        floor = per_call_ns(floor_fn, law_args)
        ours = per_call_ns(loop.law.fn, law_args)
        eso = per_call_ns(loop.observers.step, (x, x, (0.0,), q, loop.constants))
        start = time.perf_counter()
        native = d.compile("native")
        compile_s = time.perf_counter() - start
        assert native(*law_args) == loop.law.fn(*law_args)  # bitwise the same law
        native_ns = per_call_ns(native, law_args)
        row: dict[str, Any] = {"n": n, "dag_nodes": d.node_count(), "floor_ns": floor, "sccdc_ns": ours,
                               "eso_ns": eso, "sccdc_over_floor": ours / floor, "native_ns": native_ns,
                               "native_over_floor": native_ns / floor, "native_compile_s": compile_s}
        u = d.outputs[0]
        row["tree_nodes"] = tree_size(d.graph, u)
        if row["tree_nodes"] <= TREE_LIMIT:
            names = [*d.state_vars, *d.eso_vars, *d.param_vars]
            start = time.perf_counter()
            lam = sympy.lambdify([sympy.Symbol("t"), *map(sympy.Symbol, names)], to_sympy(d.graph, u),
                                 modules="math", cse=False)
            row["lambdify_build_s"] = time.perf_counter() - start
            flat = (0.1, *x, *q, *p)
            ref = loop.law.fn(*law_args)[0]
            got = lam(*flat)
            assert math.isclose(got, ref, rel_tol=1e-9, abs_tol=1e-9), (n, got, ref)  # the same law
            row["lambdified_ns"] = per_call_ns(lam, flat, number=2000 if n >= 5 else 20000)
            row["lambdified_over_sccdc"] = row["lambdified_ns"] / ours
        print(f"   n={n}: native {native_ns:.0f} ({native_ns / floor:.1f}x floor; compiled in {compile_s:.2f} s)")
        print(f"   n={n}: floor {floor:.0f}, ESO {eso:.0f}, SCCDC {ours:.0f} ({ours / floor:.1f}x floor, "
              f"{row['dag_nodes']} DAG nodes), lambdified "
              + (f"{row['lambdified_ns']:.0f} ({row['lambdified_over_sccdc']:.1f}x ours, tree of "
                 f"{row['tree_nodes']} nodes)" if "lambdified_ns" in row
                 else f"not built: its tree has {row['tree_nodes']:.3g} nodes"), flush=True)
        rows.append(row)
    os.environ.pop("SCCDC_CACHE_DIR", None)
    return rows


def derivation(orders: range) -> list[dict[str, Any]]:
    rows = []
    print("2. derivation of SCCDC")
    for n in orders:
        with tempfile.TemporaryDirectory() as cache:
            os.environ["SCCDC_CACHE_DIR"] = cache
            cfg = make_config(chain_params(n))
            plant = build_plant(cfg)
            bank = build_eso(cfg, plant)
            tracemalloc.start()
            d = derive_cached(cfg, plant, bank, "sccdc")
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            plant2 = build_plant(cfg)
            d2 = derive_cached(cfg, plant2, build_eso(cfg, plant2), "sccdc")
            assert d2.from_cache
            start = time.perf_counter()
            loop = build_loop(cfg, "sccdc")  # what a node does at start-up, cache warm
            startup = time.perf_counter() - start
            del loop
        row = {"n": n, "derive_s": d.derive_s, "peak_mib": peak / 2**20, "cached_load_s": d2.derive_s,
               "build_loop_cached_s": startup, "dag_nodes": d.node_count()}
        print(f"   n={n}: {d.derive_s:.3f} s, peak {row['peak_mib']:.1f} MiB, cached load {d2.derive_s:.3f} s, "
              f"loop built from cache {startup:.3f} s", flush=True)
        rows.append(row)
    os.environ.pop("SCCDC_CACHE_DIR", None)
    return rows


def solve_ivp_loop(loop: Any, steps: int) -> float:
    """The same sampled-data loop, the plant integrated by ``solve_ivp`` (RK45) per period."""
    from scipy.integrate import solve_ivp

    dt = loop.cfg.dt_s
    funcs, consts = loop.funcs, loop.constants
    x, q = loop.x0, loop.q0
    ctrl = loop.law

    def rhs(t: float, y: np.ndarray, u: float) -> list[float]:
        return list(funcs.rhs((t,), tuple(y), (u,), consts))

    start = time.perf_counter()
    for k in range(steps):
        t = k * dt
        u = ctrl.compute(t, x, q)[0]
        ctrl.advance(t, x, dt)
        sol = solve_ivp(rhs, (t, t + dt), x, args=(u,), rtol=1e-9, atol=1e-12)
        xn = tuple(float(v) for v in sol.y[:, -1])
        q = loop.observers.step(x, xn, (u,), q, consts)
        x = xn
    return steps / (time.perf_counter() - start)


def floor_loop(steps: int, n: int) -> float:
    """The loop with the plant, ESO and law replaced by trivial calls: the interpreter's floor."""
    def plant(t: float, x: tuple[float, ...], u: float) -> tuple[float, ...]:
        return x

    def eso(x: Any, xn: Any, u: Any, q: Any, c: Any) -> Any:
        return q

    def law(t: Any, x: Any, q: Any, p: Any) -> tuple[float]:
        return (0.0,)

    x = q = (0.0,) * n
    start = time.perf_counter()
    for k in range(steps):
        u = law((k * 1e-4,), x, q, ())[0]
        xn = plant(k * 1e-4, x, u)
        q = eso(x, xn, (u,), q, ())
        x = xn
    return steps / (time.perf_counter() - start)


def offline() -> list[dict[str, Any]]:
    rows = []
    print("3. offline simulation (controller steps per second, median of 3)")
    for example in ("example1", "example2"):
        cfg = cfgmod.load(ROOT / "config" / f"{example}.yaml")
        loop = build_loop(cfg, "sccdc")
        res = [simulate(loop) for _ in range(3)]
        ours = statistics.median(r.steps / r.wall_s for r in res)
        native_stack = build_loop(cfg.with_overrides(["controller.backend=native"]), "sccdc")
        native = statistics.median(r.steps / r.wall_s for r in (simulate(native_stack) for _ in range(3)))
        ivp_steps = 2000
        ivp = statistics.median(solve_ivp_loop(build_loop(cfg, "sccdc"), ivp_steps) for _ in range(3))
        floor = statistics.median(floor_loop(res[0].steps, cfg.n) for _ in range(3))
        row = {"example": example, "steps": res[0].steps, "dt_s": cfg.dt_s, "sccdc_steps_per_s": ours,
               "native_steps_per_s": native,
               "solve_ivp_steps_per_s": ivp, "solve_ivp_steps": ivp_steps, "floor_steps_per_s": floor,
               "over_solve_ivp": ours / ivp, "fraction_of_floor": ours / floor}
        print(f"   {example}: ours {ours:,.0f} (native law {native:,.0f}), solve_ivp loop {ivp:,.0f} "
              f"({ours / ivp:.0f}x), "
              f"direct-call floor {floor:,.0f} (ours {ours / floor:.2f} of it)", flush=True)
        rows.append(row)
    return rows


def ros_lockstep(cycles: int, repeats: int) -> dict[str, Any]:
    print("4. ROS lockstep loop (bench/ros_bench.py)", flush=True)
    out = ROOT / "docs" / "bench-ros.json"
    subprocess.run([sys.executable, str(ROOT / "bench" / "ros_bench.py"), "--cycles", str(cycles),
                    "--repeats", str(repeats), "--json", str(out)], check=True)
    return dict(json.loads(out.read_text()))


#: (label, processes, --compose, pinning and SCHED_FIFO) of the real-time cases
#: the recorder unpinned: it is the largest CPU user, and on the plant's CPU it starved behind the
#: plant's SCHED_FIFO threads (more than half its messages lost in 10^5 cycles, 2026-12-18)
#: every CPU polling when idle (PM QoS 0): a halted vCPU of this VM ran its next 100 us of work 10-20x
#: slower (a publish after a 2 ms sleep took 110 us, 10 us with the request held; 2026-12-18)
PINNED = ["realtime.cpu_plant=0", "realtime.cpu_control=1", "realtime.fifo_priority=50",
          "realtime.cpu_dma_latency_us=0"]
NO_PM_QOS = ("realtime.cpu_dma_latency_us=-1",)
#: the target rows' law compiled (bitwise equal to the Python law), as a robot at 1 kHz would run it:
#: 8.5 against 3.1 us a controller step warm on the project's VM, paid on every sample's path
NATIVE = ("controller.backend=native",)


def realtime(cycles: int, dt_s: float, compose: tuple[str, ...], pinned: bool, handoff: bool = True,
             extra: tuple[str, ...] = (), target: str = "") -> dict[str, Any]:
    """Real time (Example 2, started on its reference): the run's own ``realtime`` metrics.

    ``target``: the issue's target the row is judged against (``1khz``, ``500hz``), if any.

    Jitter, latency and late commands are the plant's books (its wall clock at each tick
    and at each command's arrival; a command that arrives after sample k+1 was taken is
    late: the plant applies it a period late); safe-mode entries from the statuses.
    """
    from sccdc_controller import analysis, runner
    from sccdc_controller.core.errors import EXIT_BAD_RESULT, RunError

    layout = runner.layout_text(runner.process_groups(False, compose))
    polling = pinned and NO_PM_QOS[0] not in extra
    idle = "poll" if polling else "halt"
    label = (f"{1 / dt_s:g} Hz, {layout}{', pinned + SCHED_FIFO 50' if pinned else ''}"
             f"{' + CPUs polling (PM QoS 0)' if polling else ''}{', recorder unpinned' if pinned else ''}"
             f"{', estimate by topic' if not handoff and 'eso+controller' in layout else ''}"
             f"{''.join(', ' + e.replace('=', ' ') for e in extra if e not in NO_PM_QOS)}"
             f"{', CPUs halting when idle (no PM QoS request)' if NO_PM_QOS[0] in extra else ''}")
    print(f"5. real time: {label}, {cycles} cycles", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bag"
        sets = ["timing.mode=realtime", f"dt_s={dt_s}", "plant.x0=[0.0,1.5708,0.0]", *(PINNED if pinned else []),
                *extra]
        try:
            result = runner.run_stack(str(ROOT / "config" / "example2.yaml"), "sccdc", cycles * dt_s, dt_s, bag,
                                      sets, composed=False, quiet=True, stall_s=60.0, compose=compose,
                                      handoff=handoff)
        except RunError as exc:  # a row that could not finish is a result too; the other rows still run
            # the row keeps the reason, the log also each process's last lines: which node went quiet
            reason, *tails = str(exc).splitlines()
            print(f"   failed: {reason}", *(f"     {line}" for line in tails), sep="\n", flush=True)
            return {"label": label, "dt_s": dt_s, "layout": layout, "pinned": pinned, "handoff": handoff,
                    "failed": reason, "target": target, "cpus_idle": idle}
        rt = analysis.realtime_section(bag, dt_s)
        # the statuses behind the safe-mode count are the bag's: say whether it holds them all
        audit = json.loads((bag / "recording.json").read_text())
        lost = sum(int(e.get("missing") or 0) + int(e.get("tail_lost") or 0) for e in audit["topics"].values())
    # a process that exited 1 saw something bad (an untrusted source, a stop): the row finished, its
    # figures stand, and the row says so with the process's first ERROR line
    said = {name: next((line.split("] ", 1)[1] for line in result["log"]
                        if line.startswith(f"[{name}] ") and "ERROR" in line), "no ERROR line")
            for name, code in result["codes"].items() if code == EXIT_BAD_RESULT}
    row = {"label": label, "dt_s": dt_s, "layout": layout, "pinned": pinned, "handoff": handoff, **rt,
           "messages_lost": lost, "exit_1": said, "target": target, "cpus_idle": idle,
           "late_per_1e5": (rt["late"] or 0) / max(1, rt["cycles"] or 1) * 1e5}
    print(f"   jitter p50 {rt['jitter_p50_ms']:.3f} / p99 {rt['jitter_p99_ms']:.3f} ms; latency p50 "
          f"{rt['latency_p50_ms']:.3f} / p99 {rt['latency_p99_ms']:.3f} ms; late {rt['late']} of {rt['cycles']}; "
          f"safe-mode entries {rt['safe_mode_entries']}; messages the recorder lost {lost}", flush=True)
    for name, line in said.items():
        print(f"   {name} exited 1: {line}", flush=True)
    return row


def realtime_floor(cycles: int) -> list[dict[str, Any]]:
    """The machine's floor under the real-time cases: ``bench/rt_probe.py``, one probe per CPU, 1 kHz.

    Twice: the CPUs halting when idle (the machine's default), then polling (PM QoS 0, as
    the pinned real-time rows run).
    """
    rows: list[dict[str, Any]] = []
    for latency_us in (-1, 0):
        print(f"5. the machine's real-time floor: a SCHED_FIFO 50 probe on each CPU, 1 kHz, {cycles} periods, "
              f"{'CPUs halting when idle' if latency_us < 0 else 'CPUs polling (PM QoS 0)'}", flush=True)
        proc = subprocess.run([sys.executable, str(ROOT / "bench" / "rt_probe.py"), "--cycles", str(cycles),
                               "--cpu-dma-latency-us", str(latency_us)], check=False, capture_output=True, text=True)
        if proc.returncode != 0:  # no SCHED_FIFO or no PM QoS here, say: the report then lacks those rows
            print(f"   not measured: {proc.stderr.strip()}", flush=True)
            continue
        for r in json.loads(proc.stdout):
            print(f"   CPU {r['cpu']}: woke > 0.5 ms late {r['late_over_0.5ms']} times, > 1 ms "
                  f"{r['late_over_1ms']}, > 2 ms {r['late_over_2ms']}; "
                  f"p99 {r['p99_us']:.0f} us, max {r['max_us'] / 1e3:.1f} ms", flush=True)
            rows.append(r)
    return rows


def sweep_scaling(sizes: tuple[int, ...], duration_s: float) -> list[dict[str, Any]]:
    """Wall time of M runs on 1 and 2 local processes and on a Dask LocalCluster of 1 and 2 workers."""
    from sccdc_controller import sweep
    from sccdc_controller.cluster import DaskEngine, LocalEngine

    print(f"6. sweep scaling (Example 1, sweep.duration_s = {duration_s:g})", flush=True)
    rows = []
    cfg_path = str(ROOT / "config" / "example1.yaml")
    engines = {"local_1w": lambda: LocalEngine(1), "local_2w": lambda: LocalEngine(2),
               "dask_1w": lambda: DaskEngine("local", local_workers=1),
               "dask_2w": lambda: DaskEngine("local", local_workers=2)}
    for m in sizes:
        row: dict[str, Any] = {"runs": m}
        for label, make in engines.items():
            eng = make()
            try:
                with tempfile.TemporaryDirectory() as tmp:
                    doc = sweep.sweep(cfg_path, [f"sweep.duration_s={duration_s}"], "sccdc", m, 1, None, Path(tmp),
                                      engine=eng)
            finally:
                eng.close()
            row[f"wall_s_{label}"] = doc["wall_s"]
        row["speedup_2w"] = row["wall_s_local_1w"] / row["wall_s_local_2w"]
        row["dask_speedup_2w"] = row["wall_s_dask_1w"] / row["wall_s_dask_2w"]
        row["dask_overhead_ms_per_run"] = 1e3 * (row["wall_s_dask_1w"] - row["wall_s_local_1w"]) / m
        print(f"   M={m}: local 1/2 workers {row['wall_s_local_1w']:.2f} / {row['wall_s_local_2w']:.2f} s "
              f"({row['speedup_2w']:.2f}x); Dask LocalCluster 1/2 {row['wall_s_dask_1w']:.2f} / "
              f"{row['wall_s_dask_2w']:.2f} s ({row['dask_speedup_2w']:.2f}x); Dask overhead "
              f"{row['dask_overhead_ms_per_run']:.2f} ms/run", flush=True)
        rows.append(row)
    return rows


def profile_composed(cycles: int = 5000) -> dict[str, Any]:
    """cProfile of the composed loop (Example 1, lockstep, recorder on, estimate by call): where a cycle goes."""
    import pstats

    print(f"7. profile of the composed loop, {cycles} cycles (cProfile)", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        prof, bag = Path(tmp) / "composed.prof", Path(tmp) / "bag"
        env = dict(os.environ, ROS_DOMAIN_ID="59")
        subprocess.run([sys.executable, "-m", "cProfile", "-o", str(prof), "-m", "sccdc_controller.nodes.composed",
                        "--ros-args", "--params-file", str(ROOT / "config" / "example1.yaml"),
                        "-p", f"duration_s:={cycles * 1e-4!r}", "-p", "lockstep.recorder:=true",
                        "-p", "compose.handoff:=true",
                        "-p", f"bag.path:={bag}", "-p", f"bag.expect_samples:={cycles + 1}"],
                       env=env, check=True, capture_output=True, text=True, timeout=600)
        stats = pstats.Stats(str(prof))
        total = stats.total_tt  # type: ignore[attr-defined]
        rows = []
        for (file, line, func), (_cc, nc, tt, ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
            rows.append({"function": f"{Path(file).name}:{line}({func})" if line else func,
                         "calls_per_cycle": nc / cycles, "tottime_s": tt, "cumtime_s": ct})
    rows.sort(key=lambda r: -r["tottime_s"])
    top = rows[:10]
    # the recorder's two entries (neither calls the other): what it is handed by the loop's
    # publishers here (common.Tap) and what reaches its subscriptions (diagnostics, stops)
    recorder = [r["cumtime_s"] for r in rows if "recorder_node.py" in r["function"]
                and ("(on_handed)" in r["function"] or "(on_message)" in r["function"])]
    doc = {"cycles": cycles, "total_s": total, "top": top, "recorder_cumtime_s": sum(recorder) if recorder else None}
    for r in top[:6]:
        print(f"   {r['function']}: {r['calls_per_cycle']:.1f} calls/cycle, {r['tottime_s']:.2f} s own "
              f"({100 * r['tottime_s'] / total:.0f} %)", flush=True)
    return doc


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes, to check the suite runs")
    ap.add_argument("--only", help="rerun these sections (comma-separated) into the last docs/performance.json")
    args = ap.parse_args()
    started = time.time()
    doc: dict[str, Any] = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
    }
    sections = {
        "per_step": lambda: per_step(range(2, 5) if args.quick else range(2, 7)),
        "derivation": lambda: derivation(range(2, 5) if args.quick else range(2, 7)),
        "offline": offline,
        "ros": lambda: ros_lockstep(1000 if args.quick else 3000, 1 if args.quick else 3),
        # the targets: 1 kHz as a robot deploys (driver | control process | recorder), three
        # processes at 500 Hz, each over 10^5 cycles with the law compiled, with the idle CPUs
        # polling and halting (realtime.cpu_dma_latency_us 0 and -1: which one stalls less
        # changed from hour to hour on this VM); the law in Python beside them, and the rows
        # that change one thing against that; then the same without pinning, and 200 Hz (the
        # rate of the fault-injection tests)
        "realtime": lambda: [
            realtime(5000 if args.quick else 100_000, 1e-3, ("eso", "controller"), True, extra=NATIVE,
                     target="1khz"),
            realtime(5000 if args.quick else 100_000, 2e-3, (), True, extra=NATIVE, target="500hz"),
            realtime(5000 if args.quick else 100_000, 1e-3, ("eso", "controller"), True, extra=NATIVE + NO_PM_QOS,
                     target="1khz"),
            realtime(5000 if args.quick else 100_000, 2e-3, (), True, extra=NATIVE + NO_PM_QOS, target="500hz"),
            # the law in Python (the examples' controller.backend), as the 10^5 rows ran until 2026-12-23
            realtime(2000 if args.quick else 20_000, 1e-3, ("eso", "controller"), True),
            # the in-process handoff's share, side by side: the control process with the estimate by topic
            realtime(2000 if args.quick else 20_000, 1e-3, ("eso", "controller"), True, handoff=False),
            # the idle CPUs' share with the law in Python, side by side: the row above with the CPUs halting
            realtime(2000 if args.quick else 20_000, 1e-3, ("eso", "controller"), True, extra=NO_PM_QOS),
            # the recorder's takes' share, side by side: woken per message, as it was until 2026-12-18
            realtime(2000 if args.quick else 20_000, 1e-3, ("eso", "controller"), True,
                     extra=("bag.take_period_s=0",)),
            # the publishers' history as deep as it was until 2026-12-18 (1000; the default is 100)
            realtime(2000 if args.quick else 20_000, 1e-3, ("eso", "controller"), True,
                     extra=("realtime.queue_depth=1000",)),
            realtime(2000 if args.quick else 20_000, 1e-3, ("eso", "controller"), False),
            realtime(2000 if args.quick else 20_000, 1e-3, (), False),
            realtime(1000 if args.quick else 4000, 5e-3, (), False)],
        # nothing of the stack: how often this machine itself keeps a pinned FIFO thread from waking on time
        "realtime_floor": lambda: realtime_floor(5000 if args.quick else 100_000),
        # 0.4 s runs (a tenth of Example 1's sweep.duration_s): what a study costs per run, and the
        # engine's overhead against that
        "sweep": lambda: sweep_scaling((10, 100) if args.quick else (10, 100, 1000), 0.4),
        "profile": lambda: profile_composed(1000 if args.quick else 5000),
    }
    only = args.only.split(",") if args.only else list(sections)
    if args.only:  # rerun some sections into the last full document, which keeps its date
        last = json.loads((ROOT / "docs" / "performance.json").read_text())
        doc = {**last, "rerun": {**last.get("rerun", {}), **{name: doc["date"] for name in only}}}
    for name in only:
        doc[name] = sections[name]()
        # kept as each section ends: a later section that fails can be rerun alone with --only
        (ROOT / "docs" / "performance.json").write_text(json.dumps(doc, indent=2) + "\n")
    doc["wall_s"] = time.time() - started if not args.only else doc.get("wall_s", 0.0)
    (ROOT / "docs" / "performance.json").write_text(json.dumps(doc, indent=2) + "\n")
    from perf_report import write_report

    write_report(doc, ROOT / "docs" / "performance.md")
    print(f"docs/performance.md and docs/performance.json written ({doc['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/perf.py", main))
