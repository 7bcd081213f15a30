"""``sccdc run``: bring the stack up as OS processes, record, stop cleanly, report.

The nodes are started through their installed executables, found the way ``ros2 run``
finds them (``<prefix>/lib/<package>/<executable>`` through ``ament_index_python``), each
with ``--ros-args --params-file CONFIG`` plus the run's overrides. Their output is
streamed with a node prefix; the recorder's progress lines drive a progress display in
sim seconds. The run ends when the recorder has every sample; then every process gets
SIGINT, and whatever is still alive after a grace period SIGKILL, by PID, so nothing is
left behind, also on Ctrl-C. Metrics are computed from the recorded bag.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from . import bags, shm
from .core import config as cfgmod
from .core.errors import (
    EXIT_BAD_RESULT,
    EXIT_CUT,
    EXIT_INPUT,
    EXIT_MARK,
    EXIT_SIGNAL_BASE,
    InputError,
    RunError,
    RunInterruptedError,
    RunStalledError,
)
from .launching import stack_overrides

EXECUTABLES = {
    "recorder": ("sccdc_controller", "recorder_node"),
    "eso": ("sccdc_controller", "eso_node"),
    "controller": ("sccdc_controller", "controller_node"),
    "plant": ("plant_sim", "plant_sim"),
}
SUPERVISOR = ("sccdc_controller", "supervisor_node")
COMPOSED = ("sccdc_controller", "composed")
#: the order the nodes start in (the recorder first: it must not miss the first sample)
NODE_ORDER = ("recorder", "eso", "controller", "plant")


#: ``sccdc run``'s layout in lockstep where no other is asked for: the recorder in the
#: controller's process, as rosbag2's recorder runs as a component in another node's process,
#: so the loop runs in the raw ring's three processes. Recorded apart, the recorder's own
#: process costs each cycle two more DDS deliveries (the command and the status) on a loop
#: that is CPU-bound on two CPUs: 0.78x the ring against 0.89x in ``bin/sccdc-perf`` of
#: 2026-12-23 21:02 on the project's VM (README "Performance"). Real time keeps a process per
#: node: there the recorder must not share the loop's CPU time or its process's fate.
LOCKSTEP_COMPOSE = ("recorder", "controller")
#: the ``--compose`` value that asks for a process per node
SEPARATE = "none"


def compose_nodes(text: str) -> tuple[str, ...]:
    """The nodes a ``--compose`` value names ("eso,controller"), blanks dropped; ``none``: no node.

    :func:`process_groups` checks them.
    """
    if text.strip() == SEPARATE:
        return ()
    return tuple(n.strip() for n in text.split(",") if n.strip())


def chosen_compose(text: str | None, timing_mode: str) -> tuple[str, ...]:
    """The nodes ``sccdc run --compose`` puts in one process: those ``text`` names, else the mode's default.

    Not given: :data:`LOCKSTEP_COMPOSE` in lockstep, a process per node in real time.
    """
    if text is not None:
        return compose_nodes(text)
    return LOCKSTEP_COMPOSE if timing_mode == "lockstep" else ()


def layout_text(groups: list[list[str]]) -> str:
    """The processes of a run as one line: "recorder | eso+controller | plant"."""
    return " | ".join("+".join(g) for g in groups)


def process_groups(composed: bool, compose: tuple[str, ...] = ()) -> list[list[str]]:
    """The processes of a run, each the nodes it holds, in start order.

    ``composed``: one process; ``compose``: those nodes in one process, the others each in
    their own (``("eso", "controller")`` is a robot's control process beside the plant's
    driver); neither: a process per node.
    """
    bad = [n for n in compose if n not in NODE_ORDER]
    if bad or len(set(compose)) != len(compose) or len(compose) == 1:
        raise InputError(f"--compose {','.join(compose)}: expected two or more distinct nodes of "
                         f"{', '.join(NODE_ORDER)}, or {SEPARATE} (a process per node)")
    if composed or len(compose) == len(NODE_ORDER):
        return [list(NODE_ORDER)]
    together = [n for n in NODE_ORDER if n in compose]
    groups = [[n] for n in NODE_ORDER if n not in compose]
    if together:
        groups.append(together)
    return sorted(groups, key=lambda g: NODE_ORDER.index(g[0]))


def group_executable(group: list[str]) -> tuple[str, str, tuple[str, ...]]:
    """The executable of one process of :func:`process_groups`: (package, executable, arguments).

    One node: its own executable; several: ``composed`` with ``--nodes``.
    """
    if len(group) == 1:
        return (*EXECUTABLES[group[0]], ())
    return (*COMPOSED, ("--nodes", ",".join(group)))


#: exit codes of a node that stopped as asked: done (0), or at the SIGINT the runner sent
STOPPED_OK = (0, EXIT_SIGNAL_BASE + signal.SIGINT, -signal.SIGINT)


class _Signal(BaseException):
    # BaseException, like KeyboardInterrupt: no ``except Exception`` on the way may eat it
    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _signals_stop_the_stack() -> Iterator[None]:
    """Turn SIGINT, SIGTERM and SIGHUP into ``_Signal`` while the stack runs.

    The nodes run in sessions of their own (a terminal's Ctrl-C reaches only us), so
    whatever ends ``sccdc run`` - Ctrl-C, a CI timeout's SIGTERM, a closed terminal - must
    come through here for the nodes to be stopped by PID instead of orphaned.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    fired: list[int] = []

    def handler(signum: int, _frame: Any) -> None:
        # once only: a second Ctrl-C must not cut short the stop the first one started
        # (which ends in SIGKILL after its grace period anyway)
        if not fired:
            fired.append(signum)
            raise _Signal(signum)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def executable(package: str, name: str) -> Path:
    """Where ``ros2 run package name`` would look."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise InputError(f"package {package!r} is not installed (run bin/bootstrap)") from None
    path = prefix / "lib" / package / name
    if not os.access(path, os.X_OK):
        raise InputError(f"{path}: executable of {package}/{name} missing (run bin/bootstrap)")
    return path


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen[str]
    threads: list[threading.Thread] = field(default_factory=list)


class ProcessGroup:
    """The OS processes of one run, their output streamed with a prefix."""

    def __init__(self, quiet: bool = False) -> None:
        self.procs: list[Proc] = []
        self.progress_t = 0.0
        self.progress_wall = time.monotonic()
        self.quiet = quiet
        self.lock = threading.Lock()
        self.log: list[str] = []
        #: the exit code each process printed once decided (EXIT_MARK)
        self.decided: dict[str, int] = {}
        #: the processes that ended themselves in a hung teardown (EXIT_CUT)
        self.cut: set[str] = set()

    def _pump(self, name: str, stream: IO[str], err: bool) -> None:
        for raw in stream:
            line = raw.rstrip("\n")
            if line.startswith("SCCDC_PROGRESS "):
                self.progress_t = float(line.split()[1])
                self.progress_wall = time.monotonic()
                continue
            if line.startswith(EXIT_MARK + " ") and not err:
                with contextlib.suppress(ValueError):
                    self.decided[name] = int(line.split()[1])
                continue
            if line == EXIT_CUT and not err:
                self.cut.add(name)
                continue
            with self.lock:
                self.log.append(f"[{name}] {line}")
                if not self.quiet or (err and ("ERROR" in line or "error" in line)):
                    print(f"\r[{name}] {line}", file=sys.stderr, flush=True)

    def start(self, name: str, argv: list[str], env: dict[str, str]) -> Proc:
        popen = subprocess.Popen(  # noqa: S603 - our own installed executables, no shell
            argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
            start_new_session=True, bufsize=1,
        )
        proc = Proc(name, popen)
        for stream, err in ((popen.stdout, False), (popen.stderr, True)):
            assert stream is not None
            th = threading.Thread(target=self._pump, args=(name, stream, err), daemon=True)
            th.start()
            proc.threads.append(th)
        self.procs.append(proc)
        return proc

    def tails(self, lines: int = 4) -> str:
        """The last lines of every process, so a stall shows which node went quiet."""
        out = []
        with self.lock:
            for p in self.procs:
                own = [line for line in self.log if line.startswith(f"[{p.name}] ")]
                out += own[-lines:] or [f"[{p.name}] (no output at all; PID {p.popen.pid})"]
        return "\n".join(out)

    def stop(self, grace_s: float = 5.0) -> dict[str, int]:
        """SIGINT every live process, then SIGKILL after ``grace_s``; return exit codes.

        A process killed after it printed its decided exit code (``SCCDC_EXIT``: its nodes
        closed, only the middleware's teardown left) gets that code, not -9.
        """
        killed: list[str] = []
        for p in self.procs:
            if p.popen.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(p.popen.pid, signal.SIGINT)
        deadline = time.monotonic() + grace_s
        for p in self.procs:
            left = max(0.0, deadline - time.monotonic())
            try:
                p.popen.wait(timeout=left)
            except subprocess.TimeoutExpired:
                print(f"[{p.name}] did not stop within {grace_s:g} s; killing PID {p.popen.pid}",
                      file=sys.stderr)
                os.killpg(p.popen.pid, signal.SIGKILL)
                p.popen.wait()
                killed.append(p.name)
        for p in self.procs:
            for th in p.threads:
                th.join(timeout=1.0)
        codes = {p.name: int(p.popen.returncode) for p in self.procs}
        for name in killed:
            if name in self.decided:
                # its verdict was out before the teardown hung: that is its exit code
                print(f"[{name}] had decided exit code {self.decided[name]} before its teardown hung; kept",
                      file=sys.stderr)
                codes[name] = self.decided[name]
        if any(p.popen.returncode < 0 for p in self.procs) or self.cut:
            # a process ended by a signal (ours or another's), or by itself past the
            # middleware's clean-up, left its shared-memory files behind (sccdc_controller.shm)
            print(f"[sccdc] {shm.clean_zombies()}", file=sys.stderr)
        return codes


def _ros_value(name: str, value: Any) -> str:
    """``-p`` text of a ``--set`` value, typed as the schema declares it.

    ROS reads ``[0, 0]`` as an integer array, which a double-array parameter refuses;
    ``--set`` accepts it, so numbers are written as floats where the schema wants doubles.
    """
    kind = cfgmod.declaration(name).kind
    if kind == "double" and isinstance(value, (int, float)) and not isinstance(value, bool):
        value = float(value)
    elif kind == "double_array" and isinstance(value, list):
        value = [float(v) for v in value]
    # rcl reads the text as YAML and silently keeps the params file's value where the type
    # differs: an expression "1" read as an integer would never reach the node; yaml_text
    # quotes every string
    return cfgmod.yaml_text(value)


def ros_args(config: str, sets: list[str], extra: dict[str, Any], namespace: str = "") -> list[str]:
    args = ["--ros-args", "--params-file", config, *(["-r", f"__ns:={namespace}"] if namespace else [])]
    for text in sets:
        name, value = cfgmod.parse_override(text)
        if value is not None:  # null: unset, and unset in the file too (_refuse_unreachable_sets)
            args += ["-p", f"{name}:={_ros_value(name, value)}"]
    for name, value in extra.items():
        args += ["-p", f"{name}:={value}"]
    return args


def _wait_for(main: Proc, stack: ProcessGroup, start: float, duration_s: float, dt_s: float,
              stall_s: float) -> None:
    """Until ``main`` exits: fail on a dead peer or a stall, show progress in sim seconds."""
    interactive = sys.stderr.isatty()
    # without a terminal (CI logs, pipes) a line per tenth of the run instead of a live one
    next_line_t = 0.1 * duration_s
    last_shown = -1.0
    while main.popen.poll() is None:
        time.sleep(0.1)
        for p in stack.procs:
            if p is not main and p.popen.poll() is not None:
                if p.popen.returncode == EXIT_INPUT:
                    # a node that refused its configuration (an OS refusing a realtime.* request,
                    # which only the node can find out): invalid input, exit 2, in the node's words
                    for th in p.threads:
                        th.join(timeout=1.0)  # its last lines read
                    with stack.lock:
                        said = [line for line in stack.log
                                if line.startswith(f"[{p.name}] ") and "config error" in line]
                    raise InputError(f"{p.name} refused its configuration (exit {EXIT_INPUT})"
                                     + (f": {said[-1].split('config error: ', 1)[1]}" if said else ""))
                raise RunError(f"{p.name} exited with code {p.popen.returncode} before the run ended")
        if time.monotonic() - stack.progress_wall > stall_s:
            raise RunStalledError(f"no progress for {stall_s:g} s at t = {stack.progress_t:g} s; "
                                  f"last output of each process:\n{stack.tails()}", stack.progress_t)
        t = stack.progress_t
        if t == last_shown or (not interactive and t < next_line_t):
            continue
        last_shown = t
        pct = 100.0 * t / duration_s if duration_s else 100.0
        rate = t / dt_s / max(time.monotonic() - start, 1e-9)
        text = f"  running: t = {t:8.4f} / {duration_s:g} s ({pct:5.1f} %), {rate:,.0f} cycles/s"
        if interactive:
            print(f"\r{text}", end="", file=sys.stderr, flush=True)
        elif not stack.quiet:
            print(text, file=sys.stderr, flush=True)
            next_line_t = (math.floor(t / duration_s * 10) + 1) * 0.1 * duration_s
    if interactive:
        print(file=sys.stderr)


def _refuse_contradicted_sets(config: str, sets: list[str], owned: dict[str, Any]) -> None:
    """InputError where a ``--set`` gives a parameter the run sets itself another value.

    The run's own value goes to every node last and would win silently (``compose.handoff``
    from the layout, ``supervisor.enabled`` from ``--supervisor``, ``bag.*`` from ``--bag``).
    """
    named = {s.split("=", 1)[0].strip() for s in sets}
    asked = cfgmod.load(config, sets).params
    for name in sorted(named & set(owned)):
        if asked[name] != owned[name]:
            raise InputError(f"--set {name}={json.dumps(asked[name])}: this run sets {name} = "
                             f"{json.dumps(owned[name])} itself (from its options and layout: --handoff, "
                             "--compose/--composed, --supervisor, --bag, --storage, --duration, --controller); "
                             "valid here: that value, or leave it unset")


def _refuse_unreachable_sets(config: str, sets: list[str]) -> None:
    """InputError for a ``--set NAME=null`` where the params file sets NAME.

    A ROS 2 parameter override cannot unset a parameter: rcl keeps the file's value, and
    the nodes would run with it while the metrics are computed without it.
    """
    given = cfgmod.read_params_file(config)
    for text in sets:
        name, value = cfgmod.parse_override(text)
        if value is None and given.get(name) is not None:
            decl = cfgmod.declaration(name)
            raise InputError(f"--set {name}=null: {config} sets {name} = {json.dumps(given[name])}, and a ROS 2 "
                             "parameter override cannot unset it (rcl keeps the file's value); valid here: a "
                             f"{decl.kind} in {decl.range_text()}, or a copy of {config} without {name}")


def _check_sets_reached(config: str, sets: list[str], run: dict[str, Any]) -> None:
    """RunError unless every ``--set`` is what the recorder's config (run.json) holds.

    rcl drops an override it cannot apply without a word; this is the check that it did
    not, on the parameters the user named.
    """
    asked = cfgmod.load(config, sets).params
    ran = cfgmod.from_text(str(run.get("config_text", "")), config, list(run.get("sets", []))).params
    for name in sorted({cfgmod.parse_override(s)[0] for s in sets}):
        if ran.get(name) != asked[name]:
            raise RunError(f"--set {name}={json.dumps(asked[name])} did not reach the nodes: they ran with "
                           f"{name} = {json.dumps(ran.get(name))} (run.json); no metric of this run is computed")


def run_stack(config: str, law: str, duration_s: float, dt_s: float, bag: Path, sets: list[str],
              composed: bool, storage: str = "mcap", quiet: bool = False,
              stall_s: float = 30.0, supervisor: bool = False, namespace: str = "",
              compose: tuple[str, ...] = (), handoff: bool = True) -> dict[str, Any]:
    """Run the stack to the end of ``duration_s``; return wall time, exit codes, log tail.

    ``handoff``: where the ESO and the controller share a process, the estimate goes from one
    to the other by call (``compose.handoff``, nodes/handoff.py); False keeps the topics.

    ``namespace``: every node under it (``-r __ns:=NS``), the recorder included; two stacks
    in two namespaces run side by side in one domain.
    """
    if namespace and not re.fullmatch(r"(/[A-Za-z][A-Za-z0-9_]*)+", namespace):
        raise InputError(f"--namespace {namespace!r}: expected an absolute ROS namespace such as /r1 (letters, "
                         "digits, underscores; each part starting with a letter)")
    if os.environ.get("ROS_SECURITY_ENABLE", "").lower() == "true":
        raise InputError("ROS_SECURITY_ENABLE=true, but these ROS 2 wheels have no DDS security "
                       "plugins (SROS2); refusing to run unsecured. Unset it to run without security.")
    steps = round(duration_s / dt_s)
    # the launch file sets the very same (launching.stack_overrides)
    typed, rec_typed = stack_overrides(config, law, bag, duration_s=duration_s, storage=storage,
                                       supervisor=supervisor, sets=tuple(sets))
    groups = process_groups(composed, compose)
    shared = handoff and any({"eso", "controller"} <= set(g) for g in groups)
    typed["compose.handoff"] = rec_typed["compose.handoff"] = shared
    _refuse_contradicted_sets(config, sets, {**typed, **rec_typed})
    _refuse_unreachable_sets(config, sets)
    common_extra = {k: cfgmod.yaml_text(v) for k, v in typed.items()}
    rec_extra = {k: cfgmod.yaml_text(v) for k, v in rec_typed.items()}
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if os.environ.get("SCCDC_DOMAIN_PER_RUN") == "1":
        # a domain of this run's own: a second run on this host (or a test) cannot cross-talk
        env["ROS_DOMAIN_ID"] = str(10 + os.getpid() % 80)
    if not quiet:
        print(f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}, discovery "
              f"{env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')}", file=sys.stderr)
    config_text = cfgmod.read_text_file(config, "params file")

    def describe(ended: str) -> dict[str, Any]:
        # the recorder writes run.json (bags.run_description), launched by us or by a launch
        # file; written here only when it could not (killed before its close)
        path = bag / "run.json"
        if path.exists():
            doc: dict[str, Any] = bags.read_json(path, "run description")
            return doc
        doc = {"config": config, "config_text": config_text, "sets": sets, "controller": law,
               "duration_s": duration_s, "dt_s": dt_s, "steps": steps, "ended": ended, "namespace": "/"}
        path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        return doc

    stack = ProcessGroup(quiet=quiet)
    start = time.monotonic()
    with _signals_stop_the_stack():
        try:
            main = None
            for group in groups:
                extra = rec_extra if "recorder" in group else common_extra
                package, name, arguments = group_executable(group)
                argv = [str(executable(package, name)), *arguments,
                        *(["--supervisor"] if supervisor and len(group) == len(NODE_ORDER) else [])]
                proc = stack.start("composed" if len(group) == len(NODE_ORDER) else "+".join(group),
                                   [*argv, *ros_args(config, sets, extra, namespace)], env)
                if "recorder" in group:
                    main = proc
                if supervisor and group[0] == "recorder" and len(group) < len(NODE_ORDER):
                    stack.start("supervisor", [str(executable(*SUPERVISOR)),
                                               *ros_args(config, sets, common_extra, namespace)], env)
            assert main is not None
            _wait_for(main, stack, start, duration_s, dt_s, stall_s)
            wall = time.monotonic() - start
            codes = stack.stop()
        except _Signal as sig:
            codes = stack.stop()
            if bag.is_dir():
                describe("interrupted")
            name = signal.Signals(sig.signum).name
            raise RunInterruptedError(
                f"interrupted by {name} at t = {stack.progress_t:g} s; stopped every process by PID "
                f"({codes}); {bag} holds what was recorded until then", sig.signum) from None
        except BaseException:
            stack.stop()
            raise
    recording = _recording(bag)
    ended = "complete"
    if recording is not None and recording.get("stopped"):
        ended = "stopped"
    elif recording is not None and recording.get("failure"):
        ended = "failed"
    run = describe(ended)
    # 1: the node ran and saw something bad (an untrusted source, a stop): recording.json says what
    bad = {k: v for k, v in codes.items() if v not in (*STOPPED_OK, EXIT_BAD_RESULT)}
    if bad:
        tail = "\n".join(stack.log[-20:])
        raise RunError(f"processes failed (exit codes {bad}; 2: invalid configuration, 3: internal error):\n{tail}")
    _check_sets_reached(config, sets, run)
    return {"wall_s": wall, "steps": steps, "codes": codes, "log": stack.log, "run": run, "recording": recording}


def _recording(bag: Path) -> dict[str, Any] | None:
    path = bag / "recording.json"
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except ValueError:
        return None
    return doc if isinstance(doc, dict) else None
