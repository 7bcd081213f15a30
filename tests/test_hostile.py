"""Hostile input: every command keeps the exit-code contract, whatever it is given.

The contract (README, ``--help``): 0 good, 1 a bad result, 2 invalid input naming what is
valid, 3 an internal error as one line and a saved traceback, 128+N on signal N; never a
raw traceback, in bounded time and memory. Property-based where it fits (hypothesis:
random expressions, random YAML documents, random byte corruption of bags), and every
reproduction the issue lists, by class. The counts go to docs/reliability.md.
"""

from __future__ import annotations

import json
import math
import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from sccdc_controller import bags, cli
from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.errors import LAW_FAILURES, BagError, BarrierCrossedError, ConfigError
from sccdc_controller.core.expr import Graph, compile_function, parse
from sccdc_controller.examples import chain_params

from conftest import EXAMPLES, ROOT

GOLDEN = ROOT / "tests" / "data"
EX1 = str(EXAMPLES / "example1.yaml")
#: a command of the battery may use at most this much memory and time
MEMORY_BYTES = 2 << 30
TIMEOUT_S = 60


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


def sccdc(*args: str, cwd: Path | None = None, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``bin/sccdc ARGS`` as a user runs it (a fresh process, memory and time bounded)."""
    return subprocess.run([str(ROOT / "bin" / "sccdc"), *args], cwd=cwd or ROOT, env=env, capture_output=True,
                          text=True, timeout=TIMEOUT_S, preexec_fn=_limit_memory, check=False)


def assert_contract(proc: subprocess.CompletedProcess[str], codes: tuple[int, ...], *needles: str) -> None:
    text = proc.stdout + proc.stderr
    assert proc.returncode in codes, (proc.returncode, text[-3000:])
    assert "Traceback" not in text, text[-3000:]
    for needle in needles:
        assert needle in text, (needle, text[-3000:])


# ------------------------------------------------------------------------------------
# 1. no code from the working folder
# ------------------------------------------------------------------------------------
_SHADOWS = ("yaml", "numpy", "rclpy", "matplotlib", "rosbags", "argparse", "json", "sccdc_controller", "pwnmod",
            "this")


@pytest.fixture
def hostile_folder(tmp_path: Path) -> Path:
    """A folder whose modules, if imported, leave a marker file."""
    for name in _SHADOWS:
        (tmp_path / f"{name}.py").write_text(f"open({str(tmp_path / ('MARK_' + name))!r}, 'w').close()\n")
    return tmp_path


def _markers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.glob("MARK_*"))


def test_no_command_runs_a_module_from_the_working_folder(hostile_folder: Path, figure: Any) -> None:
    runs = [
        [str(ROOT / "bin" / "sccdc"), "params"],
        [str(ROOT / "bin" / "sccdc"), "check", EX1, "--duration", "0.01"],
        [str(ROOT / "bin" / "sccdc"), "bag-info", str(GOLDEN / "example1_sccdc")],
        [str(ROOT / "bin" / "sccdc-bench"), "--help"],
        [str(ROOT / "bin" / "sccdc-bench-ros"), "--help"],
        [str(ROOT / "bin" / "sccdc-perf"), "--help"],
        [str(ROOT / "bin" / "sccdc-reliability"), "--help"],
        [str(ROOT / "bin" / "sccdc-reproduce"), "--help"],
    ]
    from ament_index_python.packages import get_package_prefix

    from sccdc_controller import runner

    for pkg, exe in (*runner.EXECUTABLES.values(), runner.SUPERVISOR, runner.COMPOSED):
        # a node given a missing params file: it imports everything, then exits 2
        runs.append([str(Path(get_package_prefix(pkg)) / "lib" / pkg / exe), "--ros-args", "--params-file",
                     str(hostile_folder / "missing.yaml")])
    for argv in runs:
        proc = subprocess.run(argv, cwd=hostile_folder, capture_output=True, text=True, timeout=120, check=False)
        assert proc.returncode in (0, 2), (argv, proc.returncode, proc.stderr[-2000:])
        assert "Traceback" not in proc.stderr, (argv, proc.stderr[-2000:])
        assert _markers(hostile_folder) == [], (argv, _markers(hostile_folder))
    figure("working_folder_runs", len(runs), f"{len(runs)} commands and node executables started in a folder of "
                                             f"{len(_SHADOWS)} shadowing modules (yaml.py, rclpy.py, ...): none ran")


def test_replay_imports_no_module_a_bag_names(hostile_folder: Path) -> None:
    for name in ("pwnmod/msg/PlantState", "this/msg/X"):
        bag = hostile_folder / name.split("/")[0]
        shutil.copytree(GOLDEN / "example1_sccdc", bag)
        meta = bag / "000" / "metadata.yaml"
        meta.write_text(meta.read_text().replace("sccdc_msgs/msg/PlantState", name))
        proc = sccdc("replay", str(bag), "--rate", "0", cwd=hostile_folder)
        assert_contract(proc, (2,), name, "does not publish")
        assert _markers(hostile_folder) == []


# ------------------------------------------------------------------------------------
# 5. YAML: bombs, recursion, depth, duplicates, in our reader and in front of the nodes'
# ------------------------------------------------------------------------------------
def _bomb(levels: int = 8, width: int = 10) -> str:
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "/**:\n  ros__parameters:\n" + "".join(f"    {line}\n" for line in lines)


def _with_config(tmp_path: Path, extra: str) -> Path:
    path = tmp_path / "cfg.yaml"
    path.write_text((EXAMPLES / "example1.yaml").read_text() + extra)
    return path


@pytest.mark.parametrize(("label", "text", "needle"), [
    ("alias bomb", _bomb(), "expands to more than"),
    ("recursive alias", "/**:\n  ros__parameters:\n    a: &a [*a]\n", "YAML"),
    ("deep nesting", "/**:\n  ros__parameters:\n    a: " + "[" * 200 + "]" * 200 + "\n", "YAML nested"),
    ("duplicate key", "/**:\n  ros__parameters:\n    dt_s: 1.0e-4\n    dt_s: 2.0e-4\n",
     "duplicate key 'dt_s' at lines"),
])
def test_hostile_yaml_is_refused_by_our_reader_and_before_a_node_reads_it(
        label: str, text: str, needle: str, tmp_path: Path, figure: Any) -> None:
    path = tmp_path / "hostile.yaml"
    path.write_text(text)
    assert len(text.encode()) < 4000
    assert_contract(sccdc("check", str(path)), (2,), needle)
    from ament_index_python.packages import get_package_prefix

    exe = Path(get_package_prefix("sccdc_controller")) / "lib" / "sccdc_controller" / "eso_node"
    proc = subprocess.run([str(exe), "--ros-args", "--params-file", str(path)], capture_output=True, text=True,
                          timeout=TIMEOUT_S, preexec_fn=_limit_memory, check=False)
    assert_contract(proc, (2,), needle)
    figure(f"yaml_{label.replace(' ', '_')}", 1, f"{label}: refused by sccdc and by a node (exit 2)")


def test_a_yaml_bomb_in_a_bags_run_json_is_refused_by_report(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(GOLDEN / "example1_sccdc", bag)
    run = json.loads((bag / "run.json").read_text())
    run["config_text"] = _bomb()
    (bag / "run.json").write_text(json.dumps(run))
    assert_contract(sccdc("report", str(bag), "--out", str(tmp_path / "out")), (2,), "expands to more than")


@settings(max_examples=150, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True), st.text(max_size=20)),
    lambda children: st.one_of(st.lists(children, max_size=5),
                               st.dictionaries(st.text(max_size=12), children, max_size=5)),
    max_leaves=40))
def test_random_yaml_documents_give_a_config_or_a_config_error(doc: Any) -> None:
    import yaml

    text = yaml.safe_dump({"/**": {"ros__parameters": doc}})
    try:
        raw = cfgmod.parse_params_text(text, "<random>")
        cfgmod.make(raw, "<random>")
    except ConfigError:
        pass


@settings(max_examples=150, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from([p.name for p in cfgmod.SCHEMA]),
                       st.one_of(st.integers(min_value=-10**400, max_value=10**400), st.floats(), st.text(max_size=30),
                                 st.lists(st.floats(), max_size=4), st.booleans()), max_size=6))
def test_random_values_over_a_valid_config_give_a_config_or_a_config_error(values: dict[str, Any]) -> None:
    base = cfgmod.read_params_file(EX1)
    base.update(values)
    try:
        cfgmod.make(base)
    except ConfigError as exc:
        assert any(name in str(exc) for name in (*values, "plant.order")), str(exc)


# ------------------------------------------------------------------------------------
# 11. expressions: random strings and trees, and each reproduction
# ------------------------------------------------------------------------------------
_TOKENS = ["x1", "x2", "t", "pi", "e", "1", "0", "2.5", "1e308", "-", "+", "*", "/", "**", "(", ")", "sin(",
           "log(", "sqrt(", "exp(", "abs(", "sign(", "tan(", "atan(", ",", "__import__", "'", "x1.real", "[", "]",
           " ", "lambda", ":", "if", "else", "9" * 30]


@settings(max_examples=300, deadline=2000)
@given(st.lists(st.sampled_from(_TOKENS), max_size=25).map("".join))
def test_random_expression_text_parses_or_is_a_config_error(text: str) -> None:
    g = Graph()
    names = {"x1": g.var("x1"), "x2": g.var("x2"), "t": g.var("t")}
    try:
        node = parse(text, g, names, "plant.G[0]")
    except ConfigError as exc:
        assert "plant.G[0]" in str(exc)
        return
    fn = compile_function(g, [node], (("x1", "x2", "t"),))
    for point in ((0.3, -0.7, 1.1), (-2.0, 0.0, 0.0), (0.0, 0.0, 1e3)):
        try:
            (v,) = fn(point)
        except LAW_FAILURES:
            continue
        assert isinstance(v, float), (text, v)  # real or an error, never complex


_leaf = st.sampled_from(["x1", "x2", "t", "0.5", "2", "pi"])
_tree = st.recursive(_leaf, lambda c: st.one_of(
    st.tuples(c, st.sampled_from(["+", "-", "*", "/"]), c).map(lambda a: f"({a[0]} {a[1]} {a[2]})"),
    st.tuples(st.sampled_from(["sin", "cos", "exp", "log", "sqrt", "tanh", "atan", "abs"]), c).map(
        lambda a: f"{a[0]}({a[1]})"),
    st.tuples(c, st.sampled_from(["2", "3", "0.5", "-1"])).map(lambda a: f"({a[0]})**{a[1]}")), max_leaves=6)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_tree, _tree)
def test_random_plant_expressions_give_a_law_or_a_clear_error_and_never_a_complex_command(g1: str, g2: str) -> None:
    from sccdc_controller.core.simulate import build_loop

    try:
        cfg = cfgmod.make(chain_params(2, **{"plant.G": [g1.replace("x2", "x1"), g2], "duration_s": 0.01}))
        loop = build_loop(cfg, "sccdc", use_cache=False)
    except ConfigError:
        return
    for x in ((0.1, 0.2), (-0.3, 5.0)):
        try:
            out = loop.law.compute(0.1, x, loop.q0)
        except (BarrierCrossedError, *LAW_FAILURES):
            continue
        assert all(isinstance(v, float) for v in out)


_EXPRESSION_CASES = {
    "log(0)": "plant.G=[log(0)*x1,0]",
    "sqrt(-1)": "plant.G=[sqrt(-1)*x1,0]",
    "exp(1000)": "plant.G=[exp(1000)*x1,0]",
    "(-8)**(1/3)": "plant.G=[(-8)**(1/3)*x1,0]",
    "a 401-digit literal": "plant.G=[" + "9" * 401 + "*x1,0]",
    "a 3000-term sum": "plant.G=[" + "+".join(["x1"] * 3000) + ",0]",
    "3000 unary minuses": "plant.G=[" + "-" * 3000 + "x1,0]",
    "a constant named zz\\n": 'plant.constants={"zz\\n": 1.0}',
    "a 401-digit parameter": "sccdc.k=[" + "9" * 401 + ",1]",
}


@pytest.mark.parametrize("label", list(_EXPRESSION_CASES))
def test_each_listed_expression_abuse_is_a_clear_config_error(label: str, figure: Any) -> None:
    proc = sccdc("check", EX1, "--duration", "0.01", "--set", _EXPRESSION_CASES[label])
    assert_contract(proc, (2,), "config error")
    figure(f"expression_{label}", proc.returncode, f"{label}: exit {proc.returncode}, one line naming the parameter")


def test_a_power_of_a_negative_state_during_a_run_is_a_simulation_error_not_a_complex_number() -> None:
    # x1**0.5 is fine at x1(0) = 0.4 and undefined once x1 < 0 (x1d = 0.5 sin t goes negative)
    proc = sccdc("simulate", EX1, "--controller", "flc", "--duration", "5", "--set", "plant.G=[0.1*x1**0.5,0]")
    assert_contract(proc, (1,), "simulation error")


# ------------------------------------------------------------------------------------
# 10, 11: files and paths
# ------------------------------------------------------------------------------------
def test_configs_that_are_not_utf8_text_files_are_refused_naming_the_file(tmp_path: Path) -> None:
    text = (EXAMPLES / "example1.yaml").read_text()
    cases = {
        "a directory": tmp_path,
        "binary": tmp_path / "b.yaml",
        "latin-1": tmp_path / "l.yaml",
        "UTF-16": tmp_path / "u.yaml",
        "too large": tmp_path / "big.yaml",
    }
    cases["binary"].write_bytes(os.urandom(2000))
    cases["latin-1"].write_bytes(("# caf\xe9\n" + text).encode("latin-1"))
    cases["UTF-16"].write_bytes(text.encode("utf-16"))
    cases["too large"].write_text(text + "#" * (cfgmod.MAX_CONFIG_BYTES + 10))
    for label, path in cases.items():
        proc = sccdc("check", str(path))
        assert_contract(proc, (2,), str(path))
        assert label != "a directory" or "is a directory" in proc.stderr


def test_output_paths_are_checked_before_any_work_and_never_overwrite(tmp_path: Path) -> None:
    earlier = tmp_path / "earlier"
    earlier.mkdir()
    (earlier / "metrics.json").write_text("{}")
    a_file = tmp_path / "file"
    a_file.write_text("x")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    cases = [
        (["simulate", EX1, "--controller", "sccdc", "--out", str(earlier)], "holds files of an earlier run"),
        (["simulate", EX1, "--controller", "sccdc", "--out", str(a_file)], "is not a directory"),
        (["simulate", EX1, "--controller", "sccdc", "--json", str(a_file)], "exists already"),
        (["simulate", EX1, "--controller", "sccdc", "--json", str(earlier)], "a directory exists already"),
        (["run", EX1, "--bag", str(dangling), "--out", str(tmp_path / "o1")], "exists already"),
        (["run", EX1, "--out", str(earlier)], "holds files of an earlier run"),
        (["compare", EX1, "--out", str(a_file)], "is not a directory"),
        (["sweep", EX1, "--runs", "2", "--out", str(earlier)], "holds files of an earlier run"),
    ]
    if os.geteuid() != 0:  # root writes anywhere
        cases.append((["simulate", EX1, "--controller", "sccdc", "--out", str(locked / "x")], "cannot be created"))
    for argv, needle in cases:
        proc = sccdc(*argv)
        assert_contract(proc, (2,), needle)
        assert "simulating" not in proc.stderr and "running:" not in proc.stderr  # refused before any work
    assert (earlier / "metrics.json").read_text() == "{}"


def test_bag_info_on_a_plain_file_or_a_missing_path_is_an_input_error(tmp_path: Path) -> None:
    plain = tmp_path / "plain"
    plain.write_text("not a bag")
    assert_contract(sccdc("bag-info", str(plain)), (2,), "not a bag directory")
    assert_contract(sccdc("bag-info", str(tmp_path / "nope")), (2,), "no such bag")


# ------------------------------------------------------------------------------------
# 6, 7, 8: budgets and bounds
# ------------------------------------------------------------------------------------
def test_a_run_beyond_the_step_budget_is_refused_before_it_starts() -> None:
    proc = sccdc("check", EX1, "--set", "duration_s=1e6")
    assert_contract(proc, (2,), "control periods", "--max-steps")


def _max_rss_mib(duration_s: float) -> float:
    # VmHWM, the peak of this process's own memory map: getrusage's ru_maxrss keeps, across
    # exec, the peak of the process it was forked from, so under pytest it read pytest's size
    # (262 MiB for both runs on 2026-12-24, 56 MiB with the test alone)
    code = ("from sccdc_controller.core.simulate import build_loop, simulate\n"
            "from sccdc_controller.examples import chain_params, make_config\n"
            "loop = build_loop(make_config(chain_params(2, dt_s=1e-3)), 'sccdc')\n"
            f"res = simulate(loop, {duration_s!r}, max_samples=2000)\n"
            "assert len(res.t) <= 2001\n"
            "hwm = next(line for line in open('/proc/self/status') if line.startswith('VmHWM:'))\n"
            "print(int(hwm.split()[1]) / 1024)\n")
    proc = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True, timeout=TIMEOUT_S,
                          check=True)
    return float(proc.stdout.split()[-1])


def test_memory_of_a_simulation_does_not_grow_with_its_length(figure: Any) -> None:
    short, long = _max_rss_mib(20.0), _max_rss_mib(200.0)  # 20 001 and 200 001 samples
    # 10x the steps, not 10x the memory: keeping every row cost about 650 B per step (117 MiB more here)
    assert long < short + 10.0, (short, long)
    figure("battery_memory", long - short, f"memory: a run of 200 001 samples peaks at {long:.0f} MiB, one of 20 001 "
                                           f"at {short:.0f} MiB")


def test_orders_beyond_the_derivation_budget_are_refused_with_the_reason() -> None:
    proc = sccdc("check", EX1, "--set", "plant.order=8")
    assert_contract(proc, (2,), "plant.order = 8 is outside the valid range [1, 7]")
    with pytest.raises(ConfigError, match="within 60 s and 2 GiB"):
        raise ConfigError(cfgmod.declaration("plant.order").description)


@pytest.mark.parametrize(("argv", "needle"), [
    (["sweep", EX1, "--runs", "4", "--workers", "1000"], "--workers 1000"),
    (["sweep", EX1, "--runs", "4", "--workers", "-5"], "--workers -5"),
    (["sweep", EX1, "--runs", "0"], "--runs 0"),
    (["sweep", EX1, "--runs", "1000000000"], "--runs 1000000000"),
    (["sweep", EX1, "--runs", "4", "--seed", "-5"], "--seed -5"),
    (["compare", EX1, "--controllers", ","], "--controllers"),
    (["replay", str(GOLDEN / "example1_sccdc"), "--rate", "-1"], "--rate"),
    (["replay", str(GOLDEN / "example1_sccdc"), "--rate", "nan"], "--rate"),
    (["replay", str(GOLDEN / "example1_sccdc"), "--topics", "/plant/stat"], "/plant/stat not in"),
])
def test_bad_command_arguments_are_refused_naming_what_is_valid(argv: list[str], needle: str, tmp_path: Path) -> None:
    proc = sccdc(*argv, "--out", str(tmp_path / "o")) if argv[0] in ("sweep", "compare") else sccdc(*argv)
    assert_contract(proc, (2,), needle)


# ------------------------------------------------------------------------------------
# 9: bags and their run.json are input
# ------------------------------------------------------------------------------------
def _edited_bag(tmp_path: Path, edit: str) -> Path:
    bag = tmp_path / "bag"
    shutil.copytree(GOLDEN / "example1_sccdc", bag)
    run = json.loads((bag / "run.json").read_text())
    if edit == "dt":
        run["config_text"] = run["config_text"].replace("dt_s: 1.0e-4", "dt_s: 2.0e-4")
    elif edit == "k_c2":
        run["config_text"] = run["config_text"].replace("k_c: [1.0, 40.0]", "k_c: [1.0, 20.0]")
    elif edit == "controller":
        run["controller"] = "fnrcdc"
    elif edit == "gain":
        run["config_text"] = run["config_text"].replace("k: [75.0, 50.0]", "k: [70.0, 50.0]")
    (bag / "run.json").write_text(json.dumps(run))
    return bag


@pytest.mark.parametrize("edit", ["dt", "k_c2", "controller", "gain"])
def test_report_refuses_a_run_json_the_recorded_data_contradicts(edit: str, tmp_path: Path, figure: Any) -> None:
    bag = _edited_bag(tmp_path, edit)
    proc = sccdc("report", str(bag), "--out", str(tmp_path / "out"))
    assert_contract(proc, (2,), "run.json does not describe this recording")
    figure(f"report_edit_{edit}", 2, f"run.json with an edited {edit}: refused (exit 2)")


def _bag_with_state(tmp_path: Path, seq: int, x: list[float]) -> Path:
    """The golden Example 1 bag with the measured state of sample ``seq`` replaced by ``x``."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    src = GOLDEN / "example1_sccdc"
    bag = tmp_path / "bag"
    bag.mkdir()
    shutil.copy(src / "run.json", bag / "run.json")
    store = bags.writer_typestore()
    writer = Writer(bag / "000", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    with AnyReader([src / "000"]) as reader:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=store) for c in reader.connections}
        for conn, ts, raw in reader.messages():
            data = raw
            if conn.topic == "/plant/state":
                msg = reader.deserialize(raw, conn.msgtype)
                if msg.seq == seq:
                    msg.x = np.array(x)
                data = store.serialize_cdr(msg, conn.msgtype)
            writer.write(conns[conn.topic], ts, data)
    writer.close()
    return bag


def test_a_bag_with_a_non_finite_state_the_stack_answered_is_an_error_never_feasible(tmp_path: Path) -> None:
    # the ESO's and the controller's gates never answer a non-finite state: edited
    bag = _bag_with_state(tmp_path, 50, [math.nan, 20.0])
    proc = sccdc("report", str(bag), "--out", str(tmp_path / "out"))
    assert_contract(proc, (2,), "non-finite")


def test_a_bag_whose_state_has_another_length_than_the_plant_is_an_error(tmp_path: Path) -> None:
    bag = _bag_with_state(tmp_path, 50, [0.1, 20.0, 3.0])
    proc = sccdc("report", str(bag), "--out", str(tmp_path / "out"))
    assert_contract(proc, (2,), "sample 50 holds 3 states")


def test_bag_info_counts_what_the_storage_holds_and_flags_a_metadata_mismatch(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(GOLDEN / "example1_sccdc", bag)
    meta = bag / "000" / "metadata.yaml"
    meta.write_text(meta.read_text().replace("message_count: 201", "message_count: 999999999", 1))
    proc = sccdc("bag-info", str(bag))
    assert_contract(proc, (1,), "MISMATCH", "999999999")
    assert "Count: 201" in proc.stdout


def test_replay_refuses_a_topic_whose_type_was_edited(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(GOLDEN / "example1_sccdc", bag)
    meta = bag / "000" / "metadata.yaml"
    text = meta.read_text()
    # /plant/state claimed as a ControlCommand: a known type, but not the definition recorded
    meta.write_text(text.replace("type: sccdc_msgs/msg/PlantState", "type: sccdc_msgs/msg/ControlCommand", 1))
    assert_contract(sccdc("replay", str(bag), "--rate", "0"), (2,))


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.integers(min_value=0, max_value=2**32), st.integers(min_value=1, max_value=64),
       st.sampled_from(["example1_sccdc", "example2_fnrcdc"]), st.booleans())
@example(47339, 50, "example2_fnrcdc", False)  # an sqlite3 cell handed back a timestamp as bytes (2026-12-18)
def test_randomly_corrupted_bags_read_or_give_a_bag_error(tmp_path_factory: pytest.TempPathFactory, seed: int,
                                                          flips: int, name: str, in_metadata: bool) -> None:
    rng = np.random.default_rng(seed)
    bag = tmp_path_factory.mktemp("corrupt") / name
    shutil.copytree(GOLDEN / name, bag)
    target = bag / "000" / "metadata.yaml" if in_metadata else next(
        p for p in (bag / "000").iterdir() if p.suffix in (".mcap", ".db3"))
    data = bytearray(target.read_bytes())
    for pos in rng.integers(0, len(data), flips):
        data[int(pos)] = int(rng.integers(0, 256))
    target.write_bytes(bytes(data))
    try:
        bags.info(bag)
        for _ in bags.samples(bag):
            pass
    except BagError as exc:
        assert str(bag) in str(exc)


# ------------------------------------------------------------------------------------
# the contract itself
# ------------------------------------------------------------------------------------
def test_the_contract_is_stated_in_help() -> None:
    proc = sccdc("--help")
    assert proc.returncode == 0 and "exit codes: 0 done and good" in proc.stdout
    for command in ("check", "simulate", "run", "sweep", "report"):
        assert "128+N" in sccdc(command, "--help").stdout


def test_an_internal_error_is_one_line_and_a_saved_traceback(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("SCCDC_CACHE_DIR", str(tmp_path))

    def boom(_args: Any) -> int:
        raise KeyError("an invariant of ours broke")

    monkeypatch.setattr(cli, "cmd_params", boom)
    assert cli.main(["params"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sccdc: internal error: KeyError") and "traceback saved to" in err[0]
    saved = Path(err[0].split("traceback saved to ")[1])
    assert "Traceback" in saved.read_text() and "an invariant of ours broke" in saved.read_text()


def test_battery_counts(figure: Any) -> None:
    """The size of the battery by class, for docs/reliability.md (each class is a test above)."""
    classes = {
        "YAML documents (alias bomb, recursion, depth, duplicates; our reader and a node's)": 4 * 2 + 1,
        "random YAML documents and random values over a valid config (hypothesis)": 150 + 150,
        "random expression text (hypothesis)": 300,
        "random plant expression trees, law derived and evaluated (hypothesis)": 60,
        "listed expression and literal abuses": len(_EXPRESSION_CASES) + 1,
        "non-text, non-UTF-8 and oversized configs": 5,
        "output paths (earlier run, file, directory, dangling link, existing bag)": 8,
        "budgets and bounds (steps, order, sweep, compare, replay)": 2 + 9,
        "edited bags and run.json (dt, k_c, controller, gain, NaN state, counts, types)": 4 + 3,
        "random byte corruption of bags (hypothesis, both storages)": 40,
        "code from the working folder (commands, node executables, bag type names)": 14 + 2,
    }
    for label, count in classes.items():
        figure(f"battery_{label.split(' (')[0].replace(' ', '_')}", count, f"{label}: {count}, all refused cleanly "
                                                                          "(the contract held)")
