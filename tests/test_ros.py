"""The ROS 2 loop: lockstep equals offline, bag replay regressions, parameters, layout, bags."""

from __future__ import annotations

import ast
import contextlib
import json
import math
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import EXAMPLES, ROOT, realtime_example1
from conftest import spin_until as _spin_until

rclpy = pytest.importorskip("rclpy", reason="ROS 2 wheels not importable (run through bin/test)")

from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from sccdc_controller import analysis, bags, runner  # noqa: E402
from sccdc_controller.core import config as cfgmod  # noqa: E402
from sccdc_controller.core.simulate import build_loop, simulate  # noqa: E402
from sccdc_controller.nodes import topics  # noqa: E402
from sccdc_controller.nodes.common import STACK_QOS  # noqa: E402
from sccdc_msgs.msg import ControlCommand, EsoEstimate, PlantState  # noqa: E402

GOLDEN = ROOT / "tests" / "data"


# ------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------
def _golden_config(bag: Path, tmp_path: Path) -> tuple[Path, list[str], dict[str, Any]]:
    run = json.loads((bag / "run.json").read_text())
    path = tmp_path / "config.yaml"
    path.write_text(run["config_text"])
    return path, list(run["sets"]), run


@pytest.fixture
def ros_context(request: pytest.FixtureRequest) -> Iterator[Callable[[Path, list[str]], None]]:
    """``init(config, extra -p args)``: rclpy for in-process nodes, shut down afterwards."""

    def init(config: Path, params: list[str]) -> None:
        args = ["test", "--ros-args", "--params-file", str(config), "-p", "lockstep.wait:=false"]
        for p in params:
            args += ["-p", p]
        rclpy.init(args=args)

    yield init
    rclpy.try_shutdown()


def _recorded(bag: Path, topic: str) -> list[Any]:
    return [msg for t, _, msg in bags.messages(bag, (topic,)) if t == topic]


def _sets_as_params(sets: list[str]) -> list[str]:
    return [s.replace("=", ":=", 1) for s in sets]


# ------------------------------------------------------------------------------------
# layout
# ------------------------------------------------------------------------------------
@pytest.mark.parametrize("pkg_exe", [*runner.EXECUTABLES.values(), runner.COMPOSED])
def test_each_executable_is_where_ros2_run_looks(pkg_exe: tuple[str, str]) -> None:
    from ament_index_python.packages import get_package_prefix

    pkg, exe = pkg_exe
    path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
    assert path.is_file() and path.stat().st_mode & 0o111
    assert runner.executable(pkg, exe) == path


def test_the_launch_files_processes_are_installed_executables_and_its_configs_are_installed(
        tmp_path: Path) -> None:
    from ament_index_python.packages import get_package_share_directory

    from sccdc_controller.launching import stack_processes

    share = Path(get_package_share_directory("sccdc_controller"))
    ast.parse((share / "launch" / "sccdc.launch.py").read_text())
    # what the launch file starts (tests/test_rosbag2.py runs its _stack), lockstep and real time
    started = {(pkg, exe) for config in (EXAMPLES / "example1.yaml", realtime_example1(tmp_path))
               for _, pkg, exe, _ in stack_processes(config)}
    assert started == {*runner.EXECUTABLES.values(), runner.COMPOSED}
    for pkg, exe in started:
        runner.executable(pkg, exe)
    assert (share / "config" / "example1.yaml").is_file()
    assert (share / "config" / "example2.yaml").is_file()


# ------------------------------------------------------------------------------------
# lockstep over ROS == offline simulator
# ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("example", "law", "composed", "sets"),
    [("example1", "sccdc", False, []), ("example2", "sccdc", False, []), ("example2", "pi", True, []),
     # the actuator's limits and the measurement noise live in the same core objects
     ("example1", "sccdc", True, ["plant.u_max=1e4", "plant.du_max=5e7", "plant.noise_std=[0.001,0.05]"]),
     # a recorder woken by each message, as it was before it took them every bag.take_period_s
     ("example1", "sccdc", False, ["bag.take_period_s=0"]),
     # MuJoCo as the truth, through JointState and Float64MultiArray; noise and scales round-trip too
     ("mujoco_pendulum", "sccdc", False, []),
     ("mujoco_pendulum", "fnrcdc", True, ["plant.noise_std=[0.001,0.01]", "interface.scale=[2.0,0.5]",
                                         "plant.k_c=[2.0,1.5]", "sccdc.L=[1.0,1.2]"]),
     ("mujoco_flexjoint", "sccdc", True, ["interface.applied=effort", "interface.effort_joint=motor"])],
)
def test_lockstep_over_ros_reproduces_the_offline_simulation(
        example: str, law: str, composed: bool, sets: list[str], tmp_path: Path, figure: Any) -> None:
    config = str(EXAMPLES / f"{example}.yaml")
    duration = 0.05
    bag = tmp_path / "bag"
    info = runner.run_stack(config, law, duration, cfgmod.load(config).dt_s, bag, sets, composed, quiet=True)
    cfg = cfgmod.load(config, [*sets, f"duration_s={duration}"])
    offline = simulate(build_loop(cfg, law))
    rec = analysis.result_from_bag(build_loop(cfg, law), bag, 0.0, run=info["run"])
    assert rec.x.shape == offline.x.shape == (info["steps"] + 1, cfg.n)
    # bit for bit: the nodes make the offline loop's calls on the same core objects
    for name in ("x", "u", "q", "u_applied", "x_meas"):
        np.testing.assert_array_equal(getattr(rec, name), getattr(offline, name), err_msg=name)
    worst = float(np.max(np.abs(rec.x - offline.x)))
    figure("lockstep_equal", worst, f"{example}/{law} composed={composed} {' '.join(sets)}: max |x_ros - x_offline| "
                                    f"= {worst:.3g}")
    audit = json.loads((bag / "recording.json").read_text())
    assert audit["recorded_equals_published"] is True
    for topic in topics.loop(cfg.interface.command):
        entry = audit["topics"]["/" + topic]
        assert entry["recorded"] == entry["published"] == info["steps"] + 1
    if cfg.interface.state == "joint_state":
        assert audit["topics"]["/joint_states"]["recorded"] == info["steps"] + 1


def test_run_command_prints_the_metrics_of_simulate(tmp_path: Path) -> None:
    from sccdc_controller import cli

    config = str(EXAMPLES / "example1.yaml")
    assert cli.main(["run", config, "--duration", "0.03", "--out", str(tmp_path), "--quiet",
                     "--json", str(tmp_path / "ros.json")]) == 0
    assert cli.main(["simulate", config, "--controller", "sccdc", "--duration", "0.03",
                     "--json", str(tmp_path / "off.json")]) == 0
    ros = json.loads((tmp_path / "ros.json").read_text())
    off = json.loads((tmp_path / "off.json").read_text())
    for doc in (ros, off):
        doc.pop("wall_s")
    assert ros == off
    for name in ("tracking.png", "states.png", "z.png", "input.png"):
        assert (tmp_path / name).stat().st_size > 0


# ------------------------------------------------------------------------------------
# replay regressions on the golden bags
# ------------------------------------------------------------------------------------
@pytest.mark.parametrize("bag_name", ["example1_sccdc", "example2_fnrcdc"])
def test_golden_bags_were_recorded_from_the_shipped_configs(bag_name: str, tmp_path: Path) -> None:
    # the replay tests hold the nodes to these bags; a bag of an outdated config would hold
    # them to a plant or gains nobody ships (regenerate with tests/data/README.md)
    config, sets, run = _golden_config(GOLDEN / bag_name, tmp_path)
    recorded = cfgmod.load(config, sets).params
    shipped = cfgmod.load(ROOT / run["config"], sets).params
    changed = {k: (recorded.get(k), shipped.get(k)) for k in set(recorded) | set(shipped)
               if recorded.get(k) != shipped.get(k)}
    assert changed == {}, f"{bag_name} is out of date (recorded, shipped): {changed}"


@pytest.mark.parametrize("bag_name", ["example1_sccdc", "example2_fnrcdc"])
def test_fresh_eso_node_reproduces_recorded_estimates(
    bag_name: str, tmp_path: Path, ros_context: Callable[[Path, list[str]], None]
) -> None:
    from sccdc_controller.nodes.common import make_executor
    from sccdc_controller.nodes.eso_node import EsoNode

    bag = GOLDEN / bag_name
    config, sets, run = _golden_config(bag, tmp_path)
    ros_context(config, [*_sets_as_params(sets), f"duration_s:={run['duration_s']!r}"])
    eso = EsoNode()
    probe = rclpy.create_node("probe")
    got: dict[int, EsoEstimate] = {}
    probe.create_subscription(EsoEstimate, "eso/estimate", lambda m: got.setdefault(m.state_seq, m),
                              STACK_QOS)
    state_pub = probe.create_publisher(PlantState, "plant/state", STACK_QOS)
    cmd_pub = probe.create_publisher(ControlCommand, "controller/command", STACK_QOS)
    ex = make_executor("single")
    ex.add_node(eso)
    ex.add_node(probe)
    _spin_until(ex, lambda: state_pub.get_subscription_count() >= 1
                and eso.count_publishers("plant/state") >= 1)
    recorded = {m.state_seq: m for m in _recorded(bag, "/eso/estimate")}
    commands = {m.state_seq: m for m in _recorded(bag, "/controller/command")}
    for state in _recorded(bag, "/plant/state"):
        if state.seq - 1 in commands:
            cmd = ControlCommand(state_seq=commands[state.seq - 1].state_seq, u=commands[state.seq - 1].u)
            cmd_pub.publish(cmd)
        state_pub.publish(_to_rclpy(state, PlantState))
        _spin_until(ex, lambda s=state.seq: s in got)
    assert sorted(got) == sorted(recorded)
    worst = max(float(np.max(np.abs(np.array(got[s].q) - np.array(recorded[s].q)))) for s in recorded)
    print(f"{bag_name}: {len(got)} estimates replayed, max |q - q_recorded| = {worst:.3g}")
    assert worst <= 1e-12
    eso.destroy_node()
    probe.destroy_node()


def test_the_eso_reports_a_second_command_publisher_it_counts_in_the_graph_without_taking_commands(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None]
) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from sccdc_controller.nodes.common import make_executor
    from sccdc_controller.nodes.eso_node import EsoNode

    bag = GOLDEN / "example1_sccdc"
    config, sets, run = _golden_config(bag, tmp_path)
    ros_context(config, [*_sets_as_params(sets), f"duration_s:={run['duration_s']!r}"])
    eso = EsoNode()
    probe = rclpy.create_node("probe")
    diags: list[Any] = []
    got: dict[int, EsoEstimate] = {}
    probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.extend(m.status), STACK_QOS)
    probe.create_subscription(EsoEstimate, "eso/estimate", lambda m: got.setdefault(m.state_seq, m), STACK_QOS)
    state_pub = probe.create_publisher(PlantState, "plant/state", STACK_QOS)
    cmd_pubs = [probe.create_publisher(ControlCommand, "controller/command", STACK_QOS) for _ in range(2)]
    ex = make_executor("single")
    ex.add_node(eso)
    ex.add_node(probe)
    _spin_until(ex, lambda: state_pub.get_subscription_count() >= 1 and eso.diag_pub.get_subscription_count() >= 1
                and eso.count_publishers("controller/command") == len(cmd_pubs))
    assert not eso.watch_commands  # a PlantState brings its applied input: no command is taken
    state_pub.publish(_to_rclpy(_recorded(bag, "/plant/state")[0], PlantState))
    _spin_until(ex, lambda: any(d.name == "sccdc/eso" and d.level == DiagnosticStatus.ERROR
                                and "controller/command" in d.message for d in diags))
    _spin_until(ex, lambda: 0 in got)  # the estimate goes on: the command is the plant's input, not the observer's
    assert eso.exit_code() == 1
    eso.destroy_node()
    probe.destroy_node()


@pytest.mark.parametrize("bag_name", ["example1_sccdc", "example2_fnrcdc"])
def test_fresh_controller_node_reproduces_recorded_commands(
    bag_name: str, tmp_path: Path, ros_context: Callable[[Path, list[str]], None]
) -> None:
    bag = GOLDEN / bag_name
    config, sets, run = _golden_config(bag, tmp_path)
    ros_context(config, [*_sets_as_params(sets), f"controller.law:={run['controller']}"])
    harness = _ControllerHarness()
    recorded = {m.state_seq: m.u for m in _recorded(bag, "/controller/command")}
    estimates = {m.state_seq: m for m in _recorded(bag, "/eso/estimate")}
    for state in _recorded(bag, "/plant/state"):
        harness.step(_to_rclpy(state, PlantState), _to_rclpy(estimates[state.seq], EsoEstimate))
    worst = max(abs(harness.commands[s] - recorded[s]) for s in recorded)
    print(f"{bag_name}: {len(recorded)} commands replayed, max |u - u_recorded| = {worst:.3g}")
    assert worst <= 1e-9 * max(1.0, *(abs(u) for u in recorded.values()))
    harness.close()


def test_the_controller_answers_a_sample_before_its_estimate_with_the_esos_q_to_the_bit(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None]
) -> None:
    # only the estimate of the sample before is in: the controller finishes the observer's
    # step itself (EsoEstimate.q_next), and must land on the q the ESO published for the
    # sample, and on the command that was recorded
    h, _config, _sets, states, estimates = _golden_controller(tmp_path, ros_context)
    recorded = _golden_commands()
    h.step(_to_rclpy(states[0], PlantState), _to_rclpy(estimates[0], EsoEstimate))
    for s in states[1:40]:
        h.state_pub.publish(_to_rclpy(s, PlantState))
        _spin_until(h.ex, lambda k=s.seq: k in h.commands)
        assert h.node.finished_q == (s.seq, tuple(estimates[s.seq].q))
        assert h.commands[s.seq] == recorded[s.seq]
        h.est_pub.publish(_to_rclpy(estimates[s.seq], EsoEstimate))
        _spin_until(h.ex, lambda k=s.seq: h.node.est_gate.last_seq == k)
    assert h.node.counters["finished_here"] == 39 and h.node.finishing
    h.close()


def test_an_estimate_with_half_of_the_next_step_is_not_finished_and_the_sample_waits_for_the_eso(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None]
) -> None:
    # the gate lets q_next and q_next_du each be empty or whole; one alone must not be finished
    h, _config, _sets, states, estimates = _golden_controller(tmp_path, ros_context)
    recorded = _golden_commands()
    half = _to_rclpy(estimates[0], EsoEstimate)
    half.q_next_du = []
    h.step(_to_rclpy(states[0], PlantState), half)
    h.state_pub.publish(_to_rclpy(states[1], PlantState))
    _spin_until(h.ex, lambda: h.node.state_gate.last_seq == 1)
    assert 1 not in h.commands and h.node.counters["finished_here"] == 0
    h.est_pub.publish(_to_rclpy(estimates[1], EsoEstimate))
    _spin_until(h.ex, lambda: 1 in h.commands)
    assert h.commands[1] == recorded[1]
    h.close()


def test_an_estimate_finished_here_unlike_the_esos_is_reported_and_every_later_sample_waits_for_the_eso(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None]
) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    h, _config, _sets, states, estimates = _golden_controller(tmp_path, ros_context)
    diags: list[Any] = []
    h.probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.extend(m.status), STACK_QOS)
    recorded = _golden_commands()
    h.feed(states[:9], estimates)
    off = _to_rclpy(estimates[9], EsoEstimate)
    off.q_next = [v + 1e-3 for v in off.q_next]  # as an ESO with other gains would continue
    h.step(_to_rclpy(states[9], PlantState), off)
    h.state_pub.publish(_to_rclpy(states[10], PlantState))
    _spin_until(h.ex, lambda: 10 in h.commands)
    assert h.commands[10] != recorded[10]  # the one sample answered before the difference could show
    h.est_pub.publish(_to_rclpy(estimates[10], EsoEstimate))
    _spin_until(h.ex, lambda: any(d.level == DiagnosticStatus.ERROR and "differs from the ESO" in d.message
                                  for d in diags))
    assert not h.node.finishing
    h.state_pub.publish(_to_rclpy(states[11], PlantState))
    _spin_until(h.ex, lambda: h.node.state_gate.last_seq == 11)
    assert 11 not in h.commands  # waits for the ESO's estimate of sample 11
    h.est_pub.publish(_to_rclpy(estimates[11], EsoEstimate))
    _spin_until(h.ex, lambda: 11 in h.commands)
    assert h.commands[11] == recorded[11]
    h.close()


def _to_rclpy(msg: Any, cls: Any) -> Any:
    """A rosbags-decoded message as the rclpy message class (same fields)."""
    out = cls()
    for field in cls.get_fields_and_field_types():
        value = getattr(msg, field)
        if field == "header":
            out.header.stamp.sec = value.stamp.sec
            out.header.stamp.nanosec = value.stamp.nanosec
            out.header.frame_id = value.frame_id
        elif isinstance(value, np.ndarray):
            setattr(out, field, value.tolist())
        else:
            setattr(out, field, value)
    return out


class _ControllerHarness:
    """A ControllerNode in this process, fed sample by sample, with a parameter client."""

    def __init__(self) -> None:
        from sccdc_controller.nodes.common import make_executor
        from sccdc_controller.nodes.controller_node import ControllerNode

        self.node = ControllerNode()
        self.probe = rclpy.create_node("probe")
        self.commands: dict[int, float] = {}
        self.probe.create_subscription(ControlCommand, "controller/command",
                                       lambda m: self.commands.setdefault(m.state_seq, m.u), STACK_QOS)
        self.state_pub = self.probe.create_publisher(PlantState, "plant/state", STACK_QOS)
        self.est_pub = self.probe.create_publisher(EsoEstimate, "eso/estimate", STACK_QOS)
        self.client = self.probe.create_client(SetParameters, "controller/set_parameters")
        self.ex = make_executor("single")
        self.ex.add_node(self.node)
        self.ex.add_node(self.probe)
        _spin_until(self.ex, lambda: self.state_pub.get_subscription_count() >= 1
                    and self.est_pub.get_subscription_count() >= 1 and self.client.service_is_ready())

    def step(self, state: PlantState, est: EsoEstimate) -> float:
        self.state_pub.publish(state)
        self.est_pub.publish(est)
        _spin_until(self.ex, lambda: state.seq in self.commands)
        return self.commands[state.seq]

    def feed(self, states: list[Any], estimates: dict[int, Any], finish: bool = True) -> None:
        """Step through golden-bag samples (rosbags messages), each with its estimate.

        ``finish=False`` strips the next step's first half from the estimates, so the
        controller answers each sample from the estimate fed with it, not its own.
        """
        for s in states:
            est = _to_rclpy(estimates[s.seq], EsoEstimate)
            if not finish:
                est.q_next, est.q_next_du = [], []
            self.step(_to_rclpy(s, PlantState), est)

    def set(self, name: str, value: Any) -> tuple[bool, str]:
        pv = ParameterValue()
        if isinstance(value, list):
            pv.type, pv.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, value
        elif isinstance(value, bool):
            pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, value
        elif isinstance(value, int):
            pv.type, pv.integer_value = ParameterType.PARAMETER_INTEGER, value
        elif isinstance(value, float):
            pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, value
        else:
            pv.type, pv.string_value = ParameterType.PARAMETER_STRING, value
        future = self.client.call_async(SetParameters.Request(parameters=[ParameterMsg(name=name, value=pv)]))
        _spin_until(self.ex, future.done)
        result = future.result().results[0]
        return bool(result.successful), str(result.reason)

    def close(self) -> None:
        self.node.destroy_node()
        self.probe.destroy_node()


def _golden_commands() -> dict[int, float]:
    """The Example 1 golden bag's commands, by the sample each answers."""
    return {m.state_seq: m.u for m in _recorded(GOLDEN / "example1_sccdc", "/controller/command")}


def _golden_controller(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None]
) -> tuple[_ControllerHarness, Path, list[str], list[Any], dict[int, Any]]:
    """An SCCDC controller node in this process, with the Example 1 golden bag's samples."""
    bag = GOLDEN / "example1_sccdc"
    config, sets, _ = _golden_config(bag, tmp_path)
    ros_context(config, ["controller.law:=sccdc"])
    states = _recorded(bag, "/plant/state")
    estimates = {m.state_seq: m for m in _recorded(bag, "/eso/estimate")}
    return _ControllerHarness(), config, sets, states, estimates


def test_gain_change_through_the_parameter_service_takes_effect_and_infeasible_one_is_refused(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None]
) -> None:
    h, config, sets, states, estimates = _golden_controller(tmp_path, ros_context)
    h.feed(states[:100], estimates)

    ok, reason = h.set("sccdc.k", [120.0, 60.0])
    assert ok, reason
    nxt = states[100]
    u_new = h.step(_to_rclpy(nxt, PlantState), _to_rclpy(estimates[nxt.seq], EsoEstimate))
    cfg = cfgmod.load(config, [*sets, "sccdc.k=[120.0, 60.0]"])
    ctrl = build_loop(cfg, "sccdc").law
    expected = ctrl.compute(nxt.seq * cfg.dt_s, tuple(nxt.x), tuple(estimates[nxt.seq].q))[0]
    assert u_new == pytest.approx(expected, rel=1e-12)

    # |z2| is about 3 at this sample: a barrier L2 = 1 would already be crossed
    ok, reason = h.set("sccdc.L", [0.5, 1.0])
    assert not ok and "infeasible" in reason and "z2" in reason
    ok, reason = h.set("sccdc.k", [float("nan"), 60.0])
    assert not ok and "sccdc.k[0]" in reason
    ok, reason = h.set("sccdc.k", [1.0])
    assert not ok and "expected the plant order" in reason
    ok, reason = h.set("plant.order", 3)
    assert not ok
    ok, reason = h.set("dt_s", 5.0)
    assert not ok
    ok, reason = h.set("controller.law", "flc")
    assert not ok and "cannot change" in reason
    # the refused changes left the gains as they were
    after = states[101]
    u_after = h.step(_to_rclpy(after, PlantState), _to_rclpy(estimates[after.seq], EsoEstimate))
    expected = ctrl.compute(after.seq * cfg.dt_s, tuple(after.x), tuple(estimates[after.seq].q))[0]
    assert u_after == pytest.approx(expected, rel=1e-12)
    h.close()


# ------------------------------------------------------------------------------------
# bags
# ------------------------------------------------------------------------------------
def test_bag_info_reports_topics_counts_and_types() -> None:
    for name, storage in (("example1_sccdc", "mcap"), ("example2_fnrcdc", "db3")):
        doc = bags.info(GOLDEN / name)
        assert doc["storage"] == [storage]
        assert doc["topics"]["/plant/state"] == {"type": "sccdc_msgs/msg/PlantState", "count": 201,
                                                 "metadata_count": 201}
        assert doc["mismatches"] == []
        assert doc["topics"]["/controller/command"]["count"] == 201
        assert doc["duration_s"] == pytest.approx(0.02)


def test_bag_embeds_definitions_so_it_decodes_without_our_build() -> None:
    from rosbags.highlevel import AnyReader

    split = GOLDEN / "example1_sccdc" / "000"
    with AnyReader([split]) as reader:  # no typestore given: only the embedded definitions
        conn = next(c for c in reader.connections if c.topic == "/plant/state")
        _, _, raw = next(reader.messages(connections=[conn]))
        msg = reader.deserialize(raw, conn.msgtype)
        assert msg.seq == 0 and list(msg.x) == [0.4, 20.0]


def test_missing_or_truncated_bag_files_give_a_clear_error_naming_the_file(tmp_path: Path) -> None:
    with pytest.raises(bags.BagError, match="no such bag"):
        bags.info(tmp_path / "nope")
    for name, suffix in (("example1_sccdc", ".mcap"), ("example2_fnrcdc", ".db3")):
        bag = tmp_path / name
        shutil.copytree(GOLDEN / name, bag)
        data = next((bag / "000").glob(f"*{suffix}"))
        data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
        with pytest.raises(bags.BagError) as err:
            list(bags.messages(bag))
        assert "000" in str(err.value)
        data.unlink()
        with pytest.raises(bags.BagError) as err:
            list(bags.messages(bag))
        assert "000" in str(err.value)
        (bag / "000" / "metadata.yaml").unlink()
        with pytest.raises(bags.BagError, match=r"lists 000/000\S* but \S*000 has no metadata\.yaml"):
            bags.info(bag)
        (bag / "metadata.yaml").unlink()  # nor the top-level listing: nothing left to read
        with pytest.raises(bags.BagError, match="no rosbag2 split"):
            bags.info(bag)


def test_replay_republishes_the_bag_on_its_topics(ros_context: Callable[[Path, list[str]], None]) -> None:
    ros_context(EXAMPLES / "example1.yaml", [])
    probe = rclpy.create_node("probe")
    got: list[int] = []
    probe.create_subscription(PlantState, "plant/state", lambda m: got.append(m.seq), STACK_QOS)
    from sccdc_controller.nodes.common import make_executor

    ex = make_executor("single")
    ex.add_node(probe)
    proc = subprocess.Popen([sys.executable, "-m", "sccdc_controller.cli", "replay",
                             str(GOLDEN / "example1_sccdc"), "--topics", "/plant/state", "--rate", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    end = time.monotonic() + 60
    exited: float | None = None
    while len(got) < 201 and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
        if exited is None and proc.poll() is not None:
            exited = time.monotonic()
        if exited is not None and time.monotonic() - exited > 2.0:
            break  # what was in flight has arrived by now
    out = proc.communicate(timeout=30)[0]
    assert proc.returncode == 0, out
    assert got == list(range(201)), (len(got), out)
    probe.destroy_node()


def test_recorder_refuses_to_overwrite_and_security_request_is_refused(tmp_path: Path) -> None:
    import os

    env = dict(os.environ, ROS_SECURITY_ENABLE="true")
    cmd = [sys.executable, "-m", "sccdc_controller.cli", "run", str(EXAMPLES / "example1.yaml"),
           "--duration", "0.01"]
    proc = subprocess.run([*cmd, "--out", str(tmp_path)], env=env, capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 2  # an environment it refuses to run in
    assert "no DDS security" in proc.stderr and "refusing to run unsecured" in proc.stderr
    existing = tmp_path / "bag"
    existing.mkdir()
    proc = subprocess.run([*cmd, "--bag", str(existing)], capture_output=True, text=True, timeout=60,
                          check=False)
    assert proc.returncode == 2 and "never overwritten" in proc.stderr


def test_deserialized_state_round_trips_through_rclpy() -> None:
    raw = next(r for t, _, _, r in bags.raw_messages(GOLDEN / "example1_sccdc", ("/plant/state",)))
    msg = deserialize_message(raw, PlantState)
    assert msg.seq == 0 and math.isclose(msg.x[1], 20.0)


# ------------------------------------------------------------------------------------
# hostile input
# ------------------------------------------------------------------------------------
def _hostile_classes(good: list[float]) -> dict[str, Callable[[int, int], tuple[int, int, list[float]]]]:
    """``class -> f(i, last_seq) -> (seq, stamp offset ns, values)``, one defect each."""
    return {
        "nan": lambda i, s: (s + 1 + i, 1, [math.nan, *good[1:]]),
        "+inf": lambda i, s: (s + 1 + i, 1, [math.inf, *good[1:]]),
        "-inf": lambda i, s: (s + 1 + i, 1, [*good[:-1], -math.inf]),
        "1e308": lambda i, s: (s + 1 + i, 1, [1e+308, *good[1:]]),
        "short": lambda i, s: (s + 1 + i, 1, good[:-1]),
        "long": lambda i, s: (s + 1 + i, 1, [*good, 0.0]),
        "empty": lambda i, s: (s + 1 + i, 1, []),
        "reordered": lambda i, s: (s - 1 - (i % max(1, s)), 1, good),
        "repeated_changed": lambda i, s: (s, 0, [v + 1.0 + i for v in good]),
        "stamp_backwards": lambda i, s: (s + 1, -1 - i, good),
    }


def test_hostile_messages_are_rejected_counted_and_never_reach_the_command(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None], figure: Any
) -> None:
    h, _config, _, states, estimates = _golden_controller(tmp_path, ros_context)
    outputs: list[float] = []
    h.probe.create_subscription(ControlCommand, "controller/command", lambda m: outputs.append(m.u), STACK_QOS)
    h.feed(states[:6], estimates)
    last = states[5]
    per_class = 1000
    sent = {"state": 0, "estimate": 0}
    for stream in ("state", "estimate"):
        base = _to_rclpy(last, PlantState) if stream == "state" else _to_rclpy(estimates[last.seq], EsoEstimate)
        good = list(base.x if stream == "state" else base.q)
        for _cls, make in _hostile_classes(good).items():
            for i in range(per_class):
                seq, dstamp, values = make(i, last.seq)
                msg = _to_rclpy(last, PlantState) if stream == "state" else _to_rclpy(estimates[last.seq], EsoEstimate)
                ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec + dstamp * 100_000
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
                if stream == "state":
                    msg.seq, msg.x = seq, values
                    h.state_pub.publish(msg)
                else:
                    msg.state_seq, msg.q = seq, values
                    h.est_pub.publish(msg)
                sent[stream] += 1
            gate = h.node.state_gate if stream == "state" else h.node.est_gate
            _spin_until(h.ex, lambda g=gate, st=stream: g.counters.rejected_total >= sent[st], 60)
        # the controller reads both inputs from the CDR bytes: truncated ones are refused by the
        # reader (at least 9 bytes short: into the last field, a float64)
        whole = serialize_message(base)
        pub = h.state_pub if stream == "state" else h.est_pub
        for i in range(per_class):
            pub.publish(whole[:4 + i % (len(whole) - 12)])
            sent[stream] += 1
        gate = h.node.state_gate if stream == "state" else h.node.est_gate
        _spin_until(h.ex, lambda g=gate, st=stream: g.counters.rejected_total >= sent[st], 60)
        figure(f"hostile_{stream}", gate.counters.rejected_total,
               f"hostile {stream} messages: sent {sent[stream]}, rejected {gate.counters.rejected_total}: "
               f"{gate.counters.rejected}")
        assert gate.counters.rejected_total == sent[stream]
    # the loop goes on with the next valid sample; nothing non-finite was ever commanded
    nxt = states[6]
    u = h.step(_to_rclpy(nxt, PlantState), _to_rclpy(estimates[nxt.seq], EsoEstimate))
    assert math.isfinite(u)
    assert outputs and all(math.isfinite(v) for v in outputs)
    figure("hostile_commands", len(outputs),
           f"commands published: {len(outputs)}, non-finite: 0, controller crashed: no")
    h.close()


# ------------------------------------------------------------------------------------
# parameter abuse and corrupt bags
# ------------------------------------------------------------------------------------
def _abuse_values(decl: cfgmod.Param, current: Any) -> list[tuple[str, Any]]:
    """``(label, value)`` attempts that must all be refused for this declaration."""
    out: list[tuple[str, Any]] = []
    if decl.read_only:
        return [("read-only change", current)]
    if decl.kind in ("double", "double_array"):
        scalar = decl.kind == "double"
        vals = []
        if math.isfinite(decl.lo):
            vals.append(("below", decl.lo - 1.0 if not decl.lo_open else decl.lo))
        if math.isfinite(decl.hi):
            vals.append(("above", decl.hi * 10.0 + 1.0))
        vals += [("nan", math.nan), ("inf", math.inf), ("-inf", -math.inf)]
        for label, v in vals:
            out.append((label, v if scalar else [v, *list(current[1:])]))
        out.append(("wrong type", "fast"))
    elif decl.kind == "integer":
        if math.isfinite(decl.lo):
            out.append(("below", int(decl.lo) - 1))
        if math.isfinite(decl.hi):
            out.append(("above", int(decl.hi) + 1))
        out.append(("wrong type", 2.5))
    elif decl.kind in ("string", "string_array"):
        if decl.choices:
            out.append(("not a choice", "nonsense" if decl.kind == "string" else ["nonsense"] * len(current)))
        out.append(("wrong type", 3.0))
    elif decl.kind == "bool":
        out.append(("wrong type", "yes"))
    return out


def test_every_parameter_refuses_abuse_at_runtime_and_from_yaml(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None], figure: Any) -> None:
    config = EXAMPLES / "example2.yaml"
    ros_context(config, ["controller.law:=sccdc"])
    h = _ControllerHarness()
    before = {n: p.value for n, p in h.node.get_parameters_by_prefix("").items()}
    attempted = refused = 0
    for decl in cfgmod.SCHEMA:
        if before.get(decl.name) is None or decl.name == "controller.law":
            continue  # unset optional parameters; the law is refused by its own check below
        for label, value in _abuse_values(decl, before[decl.name]):
            if isinstance(value, list) and any(isinstance(v, str) for v in value):
                ok, _ = h.set(decl.name, value[0])
            elif isinstance(value, list):
                ok, _ = h.set(decl.name, [float(v) for v in value])
            else:
                ok, _ = h.set(decl.name, value)
            attempted += 1
            refused += not ok
            assert not ok, (decl.name, label, value)
    after = {n: p.value for n, p in h.node.get_parameters_by_prefix("").items()}
    assert all(np.array_equal(np.asarray(before[n]), np.asarray(after[n])) for n in before)
    figure("parameter_abuse_runtime", refused,
           f"runtime parameter abuse: attempted {attempted}, refused {refused}, state unchanged")
    h.close()
    # the YAML path: the same validation every node runs at start-up
    base = cfgmod.read_params_file(config)
    attempted = refused = 0
    for decl in cfgmod.SCHEMA:
        current = cfgmod.load(config).params.get(decl.name)
        if current is None:
            continue
        for label, value in _abuse_values(decl, current):
            if label == "read-only change":
                continue  # read-only means "not at runtime"; a file may set it
            raw = dict(base, **{decl.name: value})
            attempted += 1
            try:
                cfgmod.validate(raw)
            except cfgmod.ConfigError as exc:
                refused += 1
                assert decl.name in str(exc)
    assert refused == attempted
    figure("parameter_abuse_yaml", refused, f"YAML parameter abuse: attempted {attempted}, refused {refused}")


@pytest.mark.parametrize("name", ["example1_sccdc", "example2_fnrcdc"])
def test_corrupt_bags_give_a_clear_error_naming_the_file_and_never_crash(name: str, tmp_path: Path,
                                                                        figure: Any) -> None:
    rng = np.random.default_rng(5)
    split_src = GOLDEN / name / "000"
    data_name = next(p.name for p in split_src.iterdir() if p.suffix in (".mcap", ".db3"))
    size = (split_src / data_name).stat().st_size
    cases: list[tuple[str, Callable[[Path], None]]] = []
    for frac in (0.01, 0.1, 0.25, 0.5, 0.75, 0.99):
        cases.append((f"truncated at {frac:.0%}",
                      lambda d, f=frac: (d / data_name).write_bytes((d / data_name).read_bytes()[: int(size * f)])))
    for k in range(6):
        def flip(d: Path, k: int = k) -> None:
            b = bytearray((d / data_name).read_bytes())
            for pos in rng.integers(0, len(b), 8 * (k + 1)):
                b[int(pos)] ^= 0xFF
            (d / data_name).write_bytes(bytes(b))
        cases.append((f"{8 * (k + 1)} flipped bytes", flip))
    cases.append(("metadata missing", lambda d: (d / "metadata.yaml").unlink()))
    cases.append(("metadata garbled", lambda d: (d / "metadata.yaml").write_bytes(rng.bytes(300))))
    cases.append(("metadata truncated",
                  lambda d: (d / "metadata.yaml").write_text((d / "metadata.yaml").read_text()[:120])))
    cases.append(("data file missing", lambda d: (d / data_name).unlink()))
    errors = uncaught = 0
    for label, damage in cases:
        bag = tmp_path / label.replace(" ", "_").replace("%", "pc")
        shutil.copytree(GOLDEN / name, bag)
        damage(bag / "000")
        try:
            list(bags.samples(bag))
        except bags.BagError as exc:
            errors += 1
            assert str(bag) in str(exc), (label, str(exc))
        except Exception as exc:
            uncaught += 1
            print(f"{name}: {label}: uncaught {type(exc).__name__}: {exc}")
    figure(f"corrupt_bags_{name}", errors,
           f"{name}: {len(cases)} corrupt bags, {errors} clear errors, {uncaught} uncaught exceptions, "
           f"{len(cases) - errors - uncaught} still readable (flips inside payload values)")
    assert uncaught == 0


def test_forged_publisher_on_the_state_topic_is_detected_and_not_acted_on(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None], figure: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    h, _config, _, states, estimates = _golden_controller(tmp_path, ros_context)
    diags: list[Any] = []
    h.probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.extend(m.status), STACK_QOS)
    h.step(_to_rclpy(states[0], PlantState), _to_rclpy(estimates[0], EsoEstimate))
    forger = rclpy.create_node("forger")
    forged_pub = forger.create_publisher(PlantState, "plant/state", STACK_QOS)
    h.ex.add_node(forger)
    _spin_until(h.ex, lambda: h.node.sources.subs["state"].get_publisher_count() == 2)
    detect_start = time.monotonic()
    forged = _to_rclpy(states[1], PlantState)
    forged.x = [0.0, -39.0]
    forged_pub.publish(forged)
    h.est_pub.publish(_to_rclpy(estimates[1], EsoEstimate))
    _spin_until(h.ex, lambda: any(d.level == DiagnosticStatus.ERROR and "forged" in d.message for d in diags))
    latency = time.monotonic() - detect_start
    assert 1 not in h.commands  # nothing was computed from either stream
    figure("forged_state", None,
           f"forged publisher: detected and reported in {latency * 1e3:.1f} ms, commands withheld: "
          f"{h.node.sources.check_.withheld}, commands sent for the forged sample: 0")
    h.ex.remove_node(forger)
    forger.destroy_node()
    _spin_until(h.ex, lambda: h.node.sources.subs["state"].get_publisher_count() == 1)
    u = h.step(_to_rclpy(states[1], PlantState), _to_rclpy(estimates[1], EsoEstimate))
    assert math.isfinite(u)
    h.close()


_FORGER = """
import os, sys, time, rclpy
from std_msgs.msg import Float64
from sccdc_controller.nodes.common import STACK_QOS
rclpy.init()
node = rclpy.create_node("forger")
pub = node.create_publisher(Float64, "gate_probe", STACK_QOS)
end = time.monotonic() + 60.0
# from its first moment, before, while and after the reader learns of it (which took 0.1-3 s)
while not os.path.exists(sys.argv[1]) and time.monotonic() < end:
    pub.publish(Float64(data=-1.0))
    time.sleep(0.0005)
node.destroy_node()  # leaves the graph at once, where a killed one would stay for its lease
rclpy.shutdown()
"""


@pytest.mark.parametrize("kind", ["events", pytest.param("single", marks=pytest.mark.xfail(
    strict=True, reason="the SingleThreadedExecutor runs a departed publisher's unmatched event before its "
                        "messages still queued, which are then trusted (common.MatchedPublishers)"))])
def test_a_publisher_gate_trusts_no_message_of_a_forged_second_publisher_and_counts_what_rmw_counts(
        kind: str, tmp_path: Path, figure: Any) -> None:
    from std_msgs.msg import Float64

    from sccdc_controller.nodes.common import SourceGate, make_executor

    cfg = cfgmod.load(EXAMPLES / "example1.yaml", [])
    assert cfg.sources.expected_publishers == 1
    rclpy.init()
    try:
        node = rclpy.create_node("gated")
        seen: list[tuple[float, bool]] = []
        sub = node.create_subscription(Float64, "gate_probe",
                                       lambda m: seen.append((m.data, gate.trusted(time.monotonic()))), STACK_QOS)
        gate = SourceGate(node, cfg, {"probe": sub})
        true_pub = node.create_publisher(Float64, "gate_probe", STACK_QOS)
        ex = make_executor(kind)
        ex.add_node(node)
        stop = tmp_path / "stop"
        forger = subprocess.Popen([sys.executable, "-c", _FORGER, str(stop)])
        try:
            end = time.monotonic() + 60
            heard = read = 0  # the forger's messages seen so far, among the first `read` of `seen`
            # until the forger has been heard for a while, then until rmw counts the true publisher alone
            while (forger.poll() is None or sub.get_publisher_count() != 1) and time.monotonic() < end:
                heard += sum(data < 0 for data, _ in seen[read:])
                read = len(seen)
                if heard >= 300:
                    stop.touch()
                true_pub.publish(Float64(data=1.0))
                ex.spin_once(timeout_sec=0.001)
        finally:
            stop.touch()
            try:
                forger.wait(timeout=30)
            except subprocess.TimeoutExpired:
                forger.kill()
                forger.wait()
        _spin_until(ex, lambda: true_pub.publish(Float64(data=1.0)) or seen[-1] == (1.0, True))
        forged = [trusted for data, trusted in seen if data < 0]
        assert len(forged) > 100 and not any(forged), (len(forged), sum(forged))
        # rmw's own count, asked now, is the reference for the one the matched events kept
        assert gate.subs["probe"].get_publisher_count() == sub.get_publisher_count() == 1
        figure("forged_burst", len(forged),
               f"a forger in another process publishing from its first moment until it leaves: {len(forged)} of its "
               f"messages reached the gated node ({kind} executor), {sum(forged)} trusted")
        node.destroy_subscription(sub)  # with the handler of its matched events
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_publisher_gate_trusts_a_joining_publisher_whose_message_comes_before_its_matched_event() -> None:
    from std_msgs.msg import Float64

    from sccdc_controller.nodes.common import SourceGate

    cfg = cfgmod.load(EXAMPLES / "example1.yaml", [])
    rclpy.init()
    try:
        node = rclpy.create_node("gated")
        sub = node.create_subscription(Float64, "gate_probe", lambda m: None, STACK_QOS)
        gate = SourceGate(node, cfg, {"probe": sub})  # no publisher yet: the events' count is 0
        pub = node.create_publisher(Float64, "gate_probe", STACK_QOS)
        # nothing spins, so the matched event waits, as it did behind a message on a loaded machine
        end = time.monotonic() + 10
        while sub.get_publisher_count() != 1 and time.monotonic() < end:
            time.sleep(0.001)
        assert gate.subs["probe"].get_publisher_count() == 0 != sub.get_publisher_count()
        # rmw's count is the reference: it matches the gate's, and no untrusted episode was opened
        assert gate.trusted(time.monotonic())
        assert gate.subs["probe"].get_publisher_count() == sub.get_publisher_count() == 1
        assert not gate.check_.episodes and gate.check_.withheld == 0
        node.destroy_publisher(pub)
        node.destroy_subscription(sub)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_publisher_gate_withholds_without_an_episode_a_message_that_beats_even_rmws_count() -> None:
    from sccdc_controller.nodes.common import SourceGate

    class Unmatched:  # a reader whose count, rmw's too, does not hold the publisher of its message yet
        topic_name = "/gate_probe"

        def get_publisher_count(self) -> int:
            return 0

    cfg = cfgmod.load(EXAMPLES / "example1.yaml", ["sources.match_lag_s=0.5"])
    lag_s = cfg.sources.match_lag_s
    rclpy.init()
    try:
        node = rclpy.create_node("gated")
        gate = SourceGate(node, cfg, {"probe": Unmatched()})
        # messages in hand, one each lag_s / 4: a match under way, withheld, no episode
        for i in range(5):
            assert not gate.trusted(i * lag_s / 4, ("probe",)) and gate.lagging and not gate.check_.episodes
        # a spell longer than lag_s: an untrusted source
        assert not gate.trusted(1.25 * lag_s, ("probe",)) and not gate.lagging
        assert len(gate.check_.episodes) == 1 and "/gate_probe has 0 publishers" in gate.reason
        # with no message in hand, a count of 0 is one at once
        fresh = SourceGate(node, cfg, {"probe": Unmatched()})
        assert not fresh.trusted(0.0) and not fresh.lagging and len(fresh.check_.episodes) == 1
        # sources.match_lag_s = 0: a message in hand at a count of 0 is one at once too
        strict = SourceGate(node, cfgmod.load(EXAMPLES / "example1.yaml", ["sources.match_lag_s=0"]),
                            {"probe": Unmatched()})
        assert not strict.trusted(0.0, ("probe",)) and not strict.lagging and len(strict.check_.episodes) == 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


# ------------------------------------------------------------------------------------
# safety supervisor
# ------------------------------------------------------------------------------------
def test_supervisor_trips_within_one_period_of_a_breach_and_stops_the_plant(tmp_path: Path, figure: Any) -> None:
    # RFC on Example 1 has no model or disturbance compensation: x2 leaves |x2| <= 40
    bag = tmp_path / "bag"
    runner.run_stack(str(EXAMPLES / "example1.yaml"), "rfc", 0.05, 1e-4, bag, [], composed=True, quiet=True,
                     supervisor=True)
    states = {m.seq: m for m in _recorded(bag, "/plant/state")}
    breach = min(s for s, m in states.items() if abs(m.x[1]) > 40.0)
    failures = [m for m in _recorded(bag, "/controller/status") if m.failure]
    assert failures and failures[0].failure.startswith("supervisor stop: |x2|")
    trip_sample = int(failures[0].failure.split("at sample ")[1])
    last_sample = max(states)
    figure("supervisor_trip", None, f"supervisor: breach at sample {breach}, trip published at sample {trip_sample} "
          f"(latency {trip_sample - breach} periods), plant's last sample {last_sample}")
    assert trip_sample == breach
    assert last_sample <= breach + 1  # the plant advanced at most the period already under way


def test_supervisor_does_not_trip_in_a_nominal_run(tmp_path: Path, figure: Any) -> None:
    bag = tmp_path / "bag"
    runner.run_stack(str(EXAMPLES / "example1.yaml"), "sccdc", 0.1, 1e-4, bag, [], composed=True, quiet=True,
                     supervisor=True)
    assert not [m for m in _recorded(bag, "/controller/status") if m.failure]
    audit = json.loads((bag / "recording.json").read_text())
    assert audit["recorded_equals_published"] and audit["topics"]["/plant/state"]["recorded"] == 1001
    figure("supervisor_nominal", 0, "supervisor: 0 false trips in 1000 nominal periods")


# ------------------------------------------------------------------------------------
# recorder killed
# ------------------------------------------------------------------------------------
@pytest.mark.parametrize("kill_after_s", [1.2, 1.9])
def test_killed_recorder_loses_at_most_the_open_split_and_closed_splits_stay_readable(
    kill_after_s: float, tmp_path: Path, figure: Any) -> None:
    import os
    import signal

    config = str(EXAMPLES / "example1.yaml")
    split_s, dt = 0.005, 1e-4
    per_split = round(split_s / dt)
    bag = tmp_path / "bag"
    extra = {"controller.law": "sccdc", "duration_s": "1.0", "lockstep.recorder": "true"}
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    loop = runner.ProcessGroup(quiet=True)
    rec = loop.start("recorder", [str(runner.executable(*runner.EXECUTABLES["recorder"])),
                                   *runner.ros_args(config, [], {**extra, "bag.path": str(bag),
                                                                 "bag.split_s": split_s})], env)
    for name in ("eso", "controller", "plant"):
        loop.start(name, [str(runner.executable(*runner.EXECUTABLES[name])), *runner.ros_args(config, [], extra)],
                    env)
    try:
        end = time.monotonic() + 30
        while loop.progress_t == 0.0:
            assert time.monotonic() < end, "the loop did not start:\n" + "\n".join(loop.log[-30:])
            time.sleep(0.05)
        time.sleep(kill_after_s)
        os.kill(rec.popen.pid, signal.SIGKILL)
        rec.popen.wait()
    finally:
        loop.stop()
    dirs = sorted(d for d in bag.iterdir() if d.is_dir())
    closed = [d for d in dirs if (d / "metadata.yaml").exists()]
    open_splits = [d for d in dirs if not (d / "metadata.yaml").exists()]
    assert len(open_splits) <= 1 and (not open_splits or open_splits[0] == dirs[-1])
    seqs: list[int] = []
    for d in closed:  # each closed split is a complete bag on its own
        seqs += [int(m.seq) for t, _, m in bags.messages(d, ("/plant/state",)) if t == "/plant/state"]
    assert seqs == list(range(len(seqs)))
    assert len(seqs) % per_split == 0 or len(seqs) % per_split == 1  # closed splits end at a split boundary
    # the top-level listing names the closed splits (a kill while a split closes can leave
    # that one, the last, off it: it is listed only once complete), and the bag reads from it
    listing = bags.read_metadata(bag / "metadata.yaml")["relative_file_paths"]
    names = [f"{d.name}/{d.name}.mcap" for d in closed]
    assert listing in (names, names[:-1])
    from_top = [int(m.seq) for _, _, m in bags.messages(bag, ("/plant/state",))]
    assert from_top == seqs[:len(from_top)] and len(seqs) - len(from_top) <= per_split + 1
    figure("recorder_kill", None,
           f"recorder SIGKILL after {kill_after_s:g} s: {len(closed)} closed splits readable, {len(seqs)} samples "
          f"kept, lost at most the open split ({per_split} samples = {split_s:g} s)")


def test_real_time_mode_paces_the_plant_by_the_wall_clock(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    # 200 Hz: what the whole stack in one process sustains on the slowest machine this suite met
    # (a 2-vCPU VM on which it kept 1 kHz one day and 1.2 ms periods another); docs/performance.md
    # measures 1 kHz itself
    duration, dt = 0.5, 5e-3
    before = time.time_ns()
    runner.run_stack(str(EXAMPLES / "example2.yaml"), "sccdc", duration, dt, bag,
                     ["timing.mode=realtime", f"dt_s={dt}"], composed=True, quiet=True)
    after = time.time_ns()
    # one time base, the receive time: the bag spans the run, no message sits at 0 (sim time)
    meta = bags.read_metadata(bag / "metadata.yaml")
    start, span = meta["starting_time"]["nanoseconds_since_epoch"], meta["duration"]["nanoseconds"]
    assert before <= start and start + span <= after
    assert 0.9 * duration * 1e9 <= span <= after - before
    assert all(f["starting_time"]["nanoseconds_since_epoch"] >= before for f in meta["files"])
    _assert_logged_when_received(bag, after)
    audit = json.loads((bag / "recording.json").read_text())
    states = audit["topics"]["/plant/state"]
    assert states["recorded"] == states["published"] == round(duration / dt) + 1
    # a wall-clock timer of period dt: the samples take (at least nearly) their sim time
    assert audit["loop_wall_s"] >= 0.9 * duration
    cfg = cfgmod.load(EXAMPLES / "example2.yaml", ["timing.mode=realtime", f"dt_s={dt}", f"duration_s={duration}"])
    rec = analysis.result_from_bag(build_loop(cfg, "sccdc"), bag, 0.0)
    assert np.all(np.abs(rec.x) <= np.array([1.0, 10.0, 10.0]))
    print(f"real time at {1 / dt:g} Hz: {states['recorded']} samples in {audit['loop_wall_s']:.3f} s wall")


def _assert_logged_when_received(bag: Path, after_ns: int) -> None:
    """Each state's and command's log time is when it was received: after the plant stamped it (its wall clock)."""
    stamped = [(ts, msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
               for _, ts, msg in bags.messages(bag, ("/plant/state", "/controller/command"))]
    assert stamped and all(stamp <= ts <= after_ns for ts, stamp in stamped)


def test_a_real_time_recorder_of_its_own_logs_what_it_takes_at_the_middlewares_receive_time_and_misses_nothing(
        tmp_path: Path) -> None:
    # three processes and a recorder that takes from the middleware (bag.take_period_s). Before
    # the plant waited for the recorder's ready (common.MatchGate) the best-effort recorder
    # missed the first samples of 6 runs in 20 (2026-12-18)
    bag = tmp_path / "bag"
    duration, dt = 0.5, 5e-3
    runner.run_stack(str(EXAMPLES / "example2.yaml"), "sccdc", duration, dt, bag,
                     ["timing.mode=realtime", f"dt_s={dt}"], composed=False, quiet=True)
    _assert_logged_when_received(bag, time.time_ns())
    audit = json.loads((bag / "recording.json").read_text())
    assert audit["topics"]["/plant/state"]["published"] == round(duration / dt) + 1
    assert audit["recorded_equals_published"], audit["topics"]
    _assert_plant_diagnostics_follow_their_samples_command(bag, round(0.1 / dt))


def _assert_plant_diagnostics_follow_their_samples_command(bag: Path, every: int) -> None:
    """Real time: each due diagnostics of the plant is there, published after its sample's command or the next sample.

    Published between the sample and its command they held the command's callback
    (bench/trace_rt.py). Now they wait for the command, or go out after the next sample where
    the command was late. The recorder receives what it is sent in one queue, so the bag's
    receive times keep that order: a diagnostics comes after its command, or after the state
    that followed its sample (the plant sends that state first).
    """
    def ns(stamp: Any) -> int:
        return int(stamp.sec) * 10**9 + int(stamp.nanosec)

    sample_of: dict[int, int] = {}
    state_at: dict[int, int] = {}
    command_at: dict[int, int] = {}
    diagnostics_at: dict[int, int] = {}
    for topic, ts, msg in bags.messages(bag, ("/plant/state", "/controller/command", "/diagnostics")):
        if topic == "/plant/state":
            sample_of[ns(msg.header.stamp)] = int(msg.seq)
            state_at.setdefault(int(msg.seq), ts)
        elif topic == "/controller/command":
            command_at.setdefault(ns(msg.header.stamp), ts)
        elif any(st.name == "sccdc/plant_sim" for st in msg.status):
            diagnostics_at.setdefault(ns(msg.header.stamp), ts)
    last = max(sample_of.values())
    due = {stamp: k for stamp, k in sample_of.items() if 0 < k < last and k % every == 0 and stamp in command_at}
    assert due and set(due) <= set(diagnostics_at), (sorted(due), sorted(diagnostics_at))
    early = {k: (diagnostics_at[stamp], command_at[stamp], state_at[k + 1]) for stamp, k in due.items()
             if diagnostics_at[stamp] < min(command_at[stamp], state_at[k + 1])}
    assert not early, early


# ------------------------------------------------------------------------------------
# observer health
# ------------------------------------------------------------------------------------
def test_diverging_observer_switches_the_controller_to_the_documented_fallback(
    tmp_path: Path, ros_context: Callable[[Path, list[str]], None], figure: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    h, config, sets, states, estimates = _golden_controller(tmp_path, ros_context)
    diags: list[Any] = []
    h.probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.extend(m.status), STACK_QOS)
    h.feed(states[:20], estimates, finish=False)  # sample 20 then waits for the (bad) estimate of its own
    assert not h.node.core.degraded  # a healthy observer: innovations ~1e-4 against a limit of 0.05 k_c
    bad = _to_rclpy(estimates[20], EsoEstimate)
    q = list(bad.q)
    q[2] += 100.0  # xh2 far from x2: the observer diverges
    bad.q = q
    u = h.step(_to_rclpy(states[20], PlantState), bad)
    cfg = cfgmod.load(config, [*sets, "controller.law=flc"])
    flc = build_loop(cfg, "flc").law
    expected = flc.compute(states[20].seq * cfg.dt_s, tuple(states[20].x), tuple(q))[0]
    assert u == pytest.approx(expected, rel=1e-12)
    _spin_until(h.ex, lambda: any(d.level == DiagnosticStatus.ERROR and "observer diverging" in d.message
                                  for d in diags))
    figure("observer_health", u,
           f"observer health: divergence detected at sample 20, fallback FLC commanded u = {u:.6g}")
    h.close()


# ------------------------------------------------------------------------------------
# sccdc run ended by a signal
# ------------------------------------------------------------------------------------
def _children(pid: int) -> list[int]:
    """PIDs whose parent is ``pid`` (from /proc; field 4 of stat, after the parenthesised name)."""
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _kill_run(proc: subprocess.Popen[str]) -> None:
    """SIGKILL a ``sccdc run`` that outlived its test, and its nodes first: killed alone, it would orphan them."""
    import signal

    for pid in _children(proc.pid):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    proc.kill()
    proc.wait()


_PARTICIPANT_THAT_IGNORES_SIGINT = """
import signal, time, rclpy
signal.signal(signal.SIGINT, signal.SIG_IGN)  # a teardown that hangs, as far as the runner can tell
rclpy.init()
node = rclpy.create_node("shm_probe")
print("up", flush=True)
time.sleep(60)
"""


def _fastdds_shm_files() -> set[str]:
    return {f for f in os.listdir("/dev/shm") if "fastrtps" in f} if os.path.isdir("/dev/shm") else set()


def test_a_process_the_runner_kills_leaves_no_shared_memory_files_behind() -> None:
    # the participant's files are told apart from others' on this host by the listing before it started
    before = _fastdds_shm_files()
    group = runner.ProcessGroup(quiet=True)
    proc = group.start("probe", [sys.executable, "-c", _PARTICIPANT_THAT_IGNORES_SIGINT], dict(os.environ))
    try:
        deadline = time.monotonic() + 20.0
        while not any(line == "[probe] up" for line in group.log):
            assert time.monotonic() < deadline and proc.popen.poll() is None, "\n".join(group.log)
            time.sleep(0.05)
        own = _fastdds_shm_files() - before
    finally:
        codes = group.stop(grace_s=0.5)
    if not own:
        pytest.skip("this participant made no shared-memory files (no SHM transport here)")
    assert codes["probe"] == -9  # it was killed, so it removed nothing itself
    left = own & _fastdds_shm_files()
    assert not left, f"left in /dev/shm: {sorted(left)}"


def test_fastdds_shm_clean_removes_unlocked_files_and_keeps_the_locked_ones() -> None:
    import fcntl

    from sccdc_controller import shm

    # a segment of a dead process (its lock file unlocked) and one of a live one (locked);
    # the names follow Fast DDS's pattern, the ids are this test's own
    ident = f"{os.getpid():08x}{int(time.time() * 1e3) & 0xFFFFFFFF:08x}"[-16:]
    dead, live = f"fastrtps_{ident[:-1]}a", f"fastrtps_{ident[:-1]}b"
    shm_dir = Path("/dev/shm")
    if not shm_dir.is_dir():
        pytest.skip("no /dev/shm")
    for name in (dead, live):
        (shm_dir / name).write_bytes(b"")
        (shm_dir / f"{name}_el").write_bytes(b"")
    try:
        with open(shm_dir / f"{live}_el", "ab") as held:
            fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
            said = shm.clean_zombies()
            assert not (shm_dir / dead).exists() and not (shm_dir / f"{dead}_el").exists(), said
            assert (shm_dir / live).exists() and (shm_dir / f"{live}_el").exists(), said
            assert "zombie segments cleaned" in said
    finally:
        for name in (dead, live):
            for f in (shm_dir / name, shm_dir / f"{name}_el"):
                f.unlink(missing_ok=True)


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_to_sccdc_run_stops_every_node_by_pid_and_keeps_the_bag(sig: str, tmp_path: Path) -> None:
    import os
    import signal
    import threading

    signum = int(getattr(signal, sig))
    proc = subprocess.Popen(
        [sys.executable, "-m", "sccdc_controller.cli", "run", str(EXAMPLES / "example1.yaml"),
         "--duration", "2", "--out", str(tmp_path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    err: list[str] = []
    running = threading.Event()

    def pump() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            err.append(line)
            if "running: t =" in line:  # the loop is past start-up and cycling
                running.set()

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    try:
        assert running.wait(60), "the loop did not start:\n" + "".join(err[-30:])
        nodes = _children(proc.pid)
        # sccdc run's lockstep layout: plant | ESO | controller+recorder
        assert len(nodes) == 3, f"expected plant, ESO, and controller with the recorder, found PIDs {nodes}"
        proc.send_signal(signum)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            _kill_run(proc)
    reader.join(timeout=5)
    text = "".join(err)
    assert proc.returncode == 128 + signum, text[-2000:]
    assert f"interrupted by {sig}" in text
    alive = [pid for pid in nodes if Path(f"/proc/{pid}").exists()]
    assert alive == [], f"node processes left behind: {alive}"
    # the recorder was stopped, not killed: what it recorded is a readable bag
    bag = tmp_path / "bag"
    info = bags.info(bag)
    assert info["messages"] > 0
    assert json.loads((bag / "run.json").read_text())["controller"] == "sccdc"
    print(f"{sig} to sccdc run: rc {proc.returncode}, {len(nodes)} node PIDs gone, "
          f"bag kept with {info['messages']} messages")


# ------------------------------------------------------------------------------------
# untrusted sources and stops during a whole run
# ------------------------------------------------------------------------------------
class _Intruder:
    """A node in this process that joins a running stack: forges commands or publishes a stop."""

    def __init__(self) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        from sccdc_controller.nodes.common import STOP_QOS, make_executor

        rclpy.init()
        self.node = rclpy.create_node("intruder")
        self.ex = make_executor("single")
        self.ex.add_node(self.node)
        self.last_u = 0.0
        self.last_state_seq = -1
        self.forged = 0
        self.cmd_pub: Any = None  # created to forge: a publisher is itself what the gates count
        self.stop_pub = self.node.create_publisher(String, "supervisor/stop", STOP_QOS)
        self.String = String
        self.forging = False
        # as `ros2 topic echo` reads (reliable, the last 10): an intruder who keeps every sample of
        # a loop faster than it falls behind it, and holds the loop's publishers back
        latest = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(ControlCommand, "controller/command", self.on_cmd, latest)
        self.node.create_subscription(PlantState, "plant/state", self.on_state, latest)

    def on_cmd(self, msg: ControlCommand) -> None:
        if msg.seq != 10**9:
            self.last_u = msg.u
            self.last_state_seq = msg.state_seq

    def on_state(self, msg: PlantState) -> None:
        if self.forging:
            # the attack of the issue: answer each state, first, with the previous command
            self.cmd_pub.publish(ControlCommand(seq=msg.seq, state_seq=msg.seq, u=self.last_u))
            self.forged += 1

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()


def _run_with(tmp_path: Path, extra: list[str], act: Callable[[_Intruder], None]) -> tuple[int, str, Path]:
    import os

    intruder = _Intruder()
    proc = subprocess.Popen([sys.executable, "-m", "sccdc_controller.cli", "run", str(EXAMPLES / "example1.yaml"),
                             "--out", str(tmp_path / "out"), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        intruder.spin(0.1)
        end = time.monotonic() + 60
        # the loop runs and is past its start-up transient (Example 1: |u| 1.3e3 at 8 ms, about
        # 1e2 from 50 ms on): the safe mode holds the last trusted command for the rest of the
        # run, open loop, and holding a start-up command drove the plant to inf (a race seen
        # in CI, 2026-12-17: forging began at sample 77)
        while intruder.last_state_seq < 1000 and time.monotonic() < end:
            intruder.spin(0.05)
        act(intruder)
        while proc.poll() is None and time.monotonic() < end + 60:
            intruder.spin(0.05)
        out = proc.communicate(timeout=60)[0]
    finally:
        if proc.poll() is None:
            _kill_run(proc)
        intruder.close()
    return proc.returncode, out, tmp_path / "out" / "bag"


def test_forged_commands_are_never_applied_and_the_run_exits_non_zero_saying_why(tmp_path: Path, figure: Any) -> None:
    def forge(intruder: _Intruder) -> None:
        intruder.cmd_pub = intruder.node.create_publisher(ControlCommand, "controller/command", STACK_QOS)
        intruder.forging = True

    # long enough that the graph shows the forged publisher to the plant well before the end:
    # the composed loop runs Example 1 at about 6 000 cycles/s (2026-12-18), 1.5 s were over first
    code, out, bag = _run_with(tmp_path, ["--duration", "5.0", "--composed"], forge)
    assert code == 1, out[-3000:]
    assert "untrusted source" in out and "/controller/command" in out, out[-3000:]
    rec = json.loads((bag / "recording.json").read_text())
    assert any(s["topic"] == "/controller/command" and s["publishers"] == 2 for s in rec["untrusted_sources"])
    states = {m.seq: m for m in _recorded(bag, "/plant/state")}
    forged_from = min(int(s["first_t_s"] / 1e-4) for s in rec["untrusted_sources"]) + 1
    applied = {states[k].u_applied for k in states if k > forged_from + 2}
    # safe mode hold (Example 1's): one value, the last trusted command, whatever was forged
    assert len(applied) == 1, sorted(applied)[:5]
    figure("forged_commands", len(states), f"forged command source: {len(states) - forged_from} samples after it "
                                           f"joined, all with the held safe command {applied.pop():.6g}; run exit 1")


def test_a_stop_from_no_supervisor_is_not_honoured_but_reported_and_the_run_exits_non_zero(
        tmp_path: Path, figure: Any) -> None:
    def stop(intruder: _Intruder) -> None:
        # the plant's, the controller's and the recorder's subscriptions matched first
        end = time.monotonic() + 30
        while intruder.stop_pub.get_subscription_count() < 3 and time.monotonic() < end:
            intruder.spin(0.01)
        intruder.stop_pub.publish(intruder.String(data="halt by an intruder"))

    # 3 s of sim time (about 9 s of wall): twice in fresh-clone CI runs (2026-12-18) a stop
    # published 2.5 s before the end of a 1 s run reached no subscriber. A reader that matches
    # the writer after the sample went out gets it on the writer's next heartbeat, which Fast
    # DDS sends every 3 s by default; the run must outlast one
    duration_s = 3.0
    code, out, bag = _run_with(tmp_path, ["--duration", str(duration_s), "--composed"], stop)
    assert code == 1, out[-3000:]
    assert "halt by an intruder" in out and "ignored: no supervisor is configured" in out, out[-3000:]
    rec = json.loads((bag / "recording.json").read_text())
    assert rec["stops"] and rec["stops"][0]["verdict"].startswith("ignored") and rec["stopped"] is None
    # the run was not cut short: every sample of Example 1 (dt_s 1e-4) up to duration_s
    assert rec["topics"]["/plant/state"]["recorded"] == round(duration_s / 1e-4) + 1
    figure("stop_foreign", 1, "a stop from no supervisor: reported at ERROR, not honoured, the run complete, exit 1")


def test_a_supervisor_trip_ends_the_run_at_once_with_exit_1_and_writes_every_result(
        tmp_path: Path, figure: Any) -> None:
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "sccdc_controller.cli", "run", str(EXAMPLES / "example1.yaml"),
                           "--controller", "rfc", "--supervisor", "--duration", "1", "--out", str(tmp_path / "out"),
                           "--quiet"], capture_output=True, text=True, timeout=120, check=False)
    wall = time.monotonic() - start
    text = proc.stdout + proc.stderr
    assert proc.returncode == 1, text[-3000:]
    assert "supervisor stop: |x2|" in text and "no progress" not in text
    out = tmp_path / "out"
    for name in ("metrics.json", "states.png", "input.png", "bag/run.json", "bag/recording.json"):
        assert (out / name).exists(), name
    assert json.loads((out / "bag" / "run.json").read_text())["ended"] == "stopped"
    report = subprocess.run([sys.executable, "-m", "sccdc_controller.cli", "report", str(out / "bag"), "--out",
                             str(tmp_path / "report")], capture_output=True, text=True, timeout=120, check=False)
    assert report.returncode == 1 and "Traceback" not in report.stderr, report.stderr[-2000:]
    figure("stop_supervisor_trip", wall, f"supervisor trip: the run ended in {wall:.1f} s (start-up included) with "
                                         "exit 1, bag, run.json, metrics and plots written; report reads the bag")


def test_sccdc_run_records_in_the_controllers_process_in_lockstep_and_apart_in_real_time_unless_told() -> None:
    from sccdc_controller.core.errors import InputError

    assert runner.process_groups(False, runner.chosen_compose(None, "lockstep")) == [
        ["recorder", "controller"], ["eso"], ["plant"]]
    separate = [["recorder"], ["eso"], ["controller"], ["plant"]]
    assert runner.process_groups(False, runner.chosen_compose(None, "realtime")) == separate
    assert runner.process_groups(False, runner.chosen_compose("none", "lockstep")) == separate
    assert runner.chosen_compose("eso,controller", "lockstep") == ("eso", "controller")
    with pytest.raises(InputError, match=r"two or more distinct nodes .*, or none"):
        runner.process_groups(False, runner.chosen_compose("none,eso", "lockstep"))


@pytest.mark.parametrize("handoff", [True, False], ids=["estimate_by_call", "estimate_by_topic"])
def test_a_control_process_of_eso_and_controller_beside_the_plant_reproduces_offline(
        handoff: bool, tmp_path: Path) -> None:
    config = str(EXAMPLES / "example2.yaml")
    assert runner.process_groups(False, ("eso", "controller")) == [["recorder"], ["eso", "controller"], ["plant"]]
    info = runner.run_stack(config, "sccdc", 0.03, 1e-4, tmp_path / "bag", [], False, quiet=True,
                            compose=("controller", "eso"), handoff=handoff)
    assert {p.split("]")[0] for p in info["log"]} >= {"[eso+controller"}
    assert (f"compose.handoff={str(handoff).lower()}" in info["run"]["sets"]) == handoff
    cfg = cfgmod.load(config, ["duration_s=0.03"])
    rec = analysis.result_from_bag(build_loop(cfg), tmp_path / "bag", 0.0, run=info["run"])
    # the same calls on the same values, whichever way the estimate travels
    np.testing.assert_array_equal(rec.x, simulate(build_loop(cfg)).x)
    audit = json.loads((tmp_path / "bag" / "recording.json").read_text())
    # the estimate is still published for the recorder, every sample of it
    assert audit["topics"]["/eso/estimate"]["recorded"] == audit["topics"]["/plant/state"]["recorded"] == 301


def _composed_pair(ros_context: Any, mode: str) -> tuple[Any, Any, list[ControlCommand]]:
    """ESO and controller of one control process (Example 2, the handoff on), their commands caught."""
    from sccdc_controller.nodes.controller_node import ControllerNode
    from sccdc_controller.nodes.eso_node import EsoNode
    from sccdc_controller.nodes.handoff import Handoff

    ros_context(EXAMPLES / "example2.yaml", ["compose.handoff:=true", f"timing.mode:={mode}",
                                             "sources.expected_publishers:=0"])
    link = Handoff()
    eso, controller = EsoNode(handoff=link), ControllerNode(handoff=link)
    sent: list[ControlCommand] = []
    controller.sink.publish = sent.append
    return eso, controller, sent


def _sample_zero(cfg: cfgmod.Config, realtime: bool) -> PlantState:
    from sccdc_controller.nodes.common import ros_time, stamp_of_ns

    msg = PlantState(seq=0, x=list(cfg.plant.x0), delta=[0.0] * cfg.n, u_applied=0.0)
    if realtime:  # the watchdog judges a state by its age
        msg.header.stamp = ros_time(stamp_of_ns(time.time_ns()))
    return msg


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_composed_control_process_checks_each_sample_once_and_answers_a_repeat_only_in_lockstep(
        mode: str, ros_context: Any) -> None:
    eso, controller, sent = _composed_pair(ros_context, mode)
    try:
        # one gate for both nodes: the controller's diagnostics count what the ESO's gate counted
        assert controller.state_gate is eso.state_gate
        sample = _sample_zero(eso.cfg, mode == "realtime")
        eso.on_state(sample)
        assert [c.state_seq for c in sent] == [0]
        assert eso.state_gate.counters.accepted == 1  # not 2: checked once, not once per node
        eso.on_state(sample)  # the plant offers it again
        assert eso.state_gate.counters.repeats == 1
        # lockstep re-sends the answer (the plant asks again when one was lost); real time does
        # not: its repeats are offers that crossed an answer the plant's matched subscription gets
        assert len(sent) == (2 if mode == "lockstep" else 1)
        assert sent[-1].u == sent[0].u
    finally:
        controller.destroy_node()
        eso.destroy_node()


def test_a_real_time_input_after_a_stall_holds_only_the_newest_sample(ros_context: Any) -> None:
    from sccdc_controller.nodes.common import input_qos, make_executor, stream_qos

    ros_context(EXAMPLES / "example2.yaml", ["timing.mode:=realtime"])
    cfg = cfgmod.load(EXAMPLES / "example2.yaml", ["timing.mode=realtime"])
    node = rclpy.create_node("stalled_input")
    got: list[int] = []
    node.create_subscription(PlantState, "stall/state", lambda m: got.append(m.seq), input_qos(cfg, watched=False))
    pub = node.create_publisher(PlantState, "stall/state", stream_qos(cfg))
    ex = make_executor("events")
    ex.add_node(node)
    try:
        _spin_until(ex, lambda: pub.get_subscription_count() >= 1)
        for k in range(30):  # the loop's thread is busy elsewhere: nothing is taken meanwhile
            pub.publish(PlantState(seq=k, x=[0.0, 0.0, 0.0]))
        time.sleep(0.2)
        _spin_until(ex, lambda: bool(got))
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        depth = cfg.params["realtime.input_depth"]
        assert got == list(range(30 - depth, 30))  # the newest, not a backlog of stale samples
    finally:
        ex.shutdown()
        node.destroy_node()


def test_the_real_time_plant_offers_sample_zero_within_every_half_deadline_and_no_more_often(
        ros_context: Any) -> None:
    from plant_sim.plant_node import PlantSimNode

    ros_context(EXAMPLES / "example2.yaml", ["timing.mode:=realtime", "sources.expected_publishers:=0"])
    plant = PlantSimNode()
    offers: list[int] = []
    tick = [0]
    publish = plant.state_pub.publish
    plant.state_pub.publish = lambda msg: (offers.append(tick[0]), publish(msg))  # type: ignore[method-assign]
    try:
        for tick[0] in range(40):  # no command answers: the loop is not closed
            plant.on_realtime_tick()
        half = plant.cfg.watchdog.deadline_periods / 2
        gaps = np.diff(offers)
        # the controller's watchdog deadline holds (a sample within every half deadline), while
        # a control process that is still starting does not find a period's worth queued
        assert offers[0] == 0 and gaps.max() <= half and gaps.min() >= half - 1
        assert not plant.started and plant.plant.k == 0
    finally:
        plant.destroy_node()


def test_a_set_that_contradicts_what_the_run_sets_itself_is_refused_before_anything_starts(tmp_path: Path) -> None:
    import re

    from sccdc_controller.core.errors import InputError

    config = str(EXAMPLES / "example1.yaml")
    for sets, run_value in ((["compose.handoff=true"], "false"), (["supervisor.enabled=true"], "false")):
        name = sets[0].split("=")[0]
        with pytest.raises(InputError, match=rf"--set {re.escape(sets[0])}: this run sets {re.escape(name)} = "
                                             rf"{run_value} itself"):
            runner.run_stack(config, "sccdc", 0.01, 1e-4, tmp_path / "bag", sets, False, quiet=True)
    assert not (tmp_path / "bag").exists()


def test_a_set_that_ros_cannot_carry_is_refused_before_anything_starts(tmp_path: Path) -> None:
    from sccdc_controller.core.errors import InputError

    # a ROS 2 override cannot unset a parameter: rcl keeps the file's value
    config = str(ROOT / "bench" / "plants" / "flexjoint.yaml")
    assert cfgmod.read_params_file(config)["plant.u_max"] == 2.0
    with pytest.raises(InputError, match=r"--set plant.u_max=null: .* sets plant.u_max = 2.0, and a ROS 2 parameter "
                                         r"override cannot unset it"):
        runner.run_stack(config, "sccdc", 0.01, 1e-3, tmp_path / "bag", ["plant.u_max=null"], False, quiet=True)
    assert not (tmp_path / "bag").exists()


def test_a_set_the_nodes_did_not_run_with_fails_the_run_naming_it() -> None:
    from sccdc_controller.core.errors import RunError

    config = str(EXAMPLES / "example1.yaml")
    text = (EXAMPLES / "example1.yaml").read_text()
    runner._check_sets_reached(config, ["eso.omega=[30.0, 30.0]"], {"config_text": text,
                                                                     "sets": ["eso.omega=[30.0, 30.0]"]})
    # what the recorder saw (run.json) lacks the override: rcl dropped it
    with pytest.raises(RunError, match=r"--set eso.omega=\[30.0, 30.0\] did not reach the nodes: they ran with "
                                       r"eso.omega = \["):
        runner._check_sets_reached(config, ["eso.omega=[30.0, 30.0]"], {"config_text": text, "sets": []})


def test_string_overrides_reach_a_node_as_strings_whatever_they_look_like(ros_context: Any) -> None:
    # rcl reads -p text as YAML and keeps the file's value where the type differs
    config = EXAMPLES / "example1.yaml"
    from sccdc_controller.core.config import yaml_text

    # as run_stack passes them: --set values, and the run's own (a bag path "123")
    args = runner.ros_args(str(config), ["controller.law=rfc"], {"bag.path": yaml_text("123")})
    rclpy.init(args=["test", *args])
    node = rclpy.create_node("probe", automatically_declare_parameters_from_overrides=True)
    try:
        assert node.get_parameter("controller.law").value == "rfc"
        assert node.get_parameter("bag.path").value == "123"
    finally:
        node.destroy_node()


@pytest.mark.parametrize("sim_time", [False, True])
def test_a_nodes_cheap_clock_reads_its_ros_clock_and_use_sim_time_cannot_change_under_it(
        ros_context: Any, sim_time: bool) -> None:
    from rclpy.parameter import Parameter

    from sccdc_controller.nodes.controller_node import ControllerNode

    ros_context(EXAMPLES / "example2.yaml", ["timing.mode:=realtime", f"use_sim_time:={str(sim_time).lower()}"])
    node = ControllerNode()
    try:
        clock = node.get_clock()
        assert clock.ros_time_is_active == sim_time
        before = clock.now().nanoseconds
        ours = node.clock_ns()
        after = clock.now().nanoseconds
        assert before <= ours <= after  # sim time: 0 throughout, as no /clock was published
        assert (ours == 0) == sim_time
        result = node.set_parameters([Parameter("use_sim_time", value=not sim_time)])[0]
        assert not result.successful and "use_sim_time" in result.reason
        assert clock.ros_time_is_active == sim_time
    finally:
        node.destroy_node()


def test_a_real_time_recording_that_lost_the_runs_last_samples_ends_when_the_loop_goes_quiet_and_counts_them(
        tmp_path: Path, ros_context: Callable[[Path, list[str]], None]) -> None:
    from sccdc_controller.nodes.common import make_executor
    from sccdc_controller.nodes.recorder_node import QUIET_S, RecorderNode

    bag = tmp_path / "bag"
    ros_context(EXAMPLES / "example2.yaml", ["timing.mode:=realtime", "dt_s:=0.001", "duration_s:=0.05",
                                             f"bag.path:={bag}", "bag.expect_samples:=51"])
    rec = RecorderNode()
    probe = rclpy.create_node("probe")
    pub = probe.create_publisher(PlantState, "plant/state", STACK_QOS)
    ex = make_executor("single")
    ex.add_node(rec)
    ex.add_node(probe)
    _spin_until(ex, lambda: pub.get_subscription_count() >= 1)
    start = time.monotonic()
    for k in range(30):  # samples 30-50 never reach the recorder
        msg = PlantState(seq=k, x=[0.0, 1.5708, 0.0], u_applied=0.0)
        msg.header.stamp = probe.get_clock().now().to_msg()
        pub.publish(msg)
        ex.spin_once(timeout_sec=0.001)
    _spin_until(ex, lambda: rec.finished, timeout_s=10 + QUIET_S)
    assert time.monotonic() - start >= QUIET_S  # not before the loop was quiet
    assert rec.tail_lost == 21 and rec.counts[topics.STATE] == 30
    assert rec.exit_code() == 1
    rec.close()
    audit = json.loads((bag / "recording.json").read_text())
    assert audit["topics"]["/plant/state"]["tail_lost"] == 21 and not audit["recorded_equals_published"]
    rec.destroy_node()
    probe.destroy_node()


@pytest.mark.parametrize("supervised", [False, True], ids=["unsupervised", "supervised"])
def test_the_recorder_latches_ready_only_once_each_of_its_readers_has_matched_a_publisher(
        supervised: bool, tmp_path: Path, ros_context: Callable[[Path, list[str]], None]) -> None:
    from std_msgs.msg import Empty, String

    from sccdc_controller.nodes.common import LATCHED_QOS, STOP_QOS, make_executor
    from sccdc_controller.nodes.recorder_node import READY_WARN_S, RecorderNode
    from sccdc_msgs.msg import ConstraintStatus

    ros_context(EXAMPLES / "example2.yaml", ["timing.mode:=realtime", f"bag.path:={tmp_path / 'bag'}",
                                             f"supervisor.enabled:={str(supervised).lower()}"])
    rec = RecorderNode()
    probe = rclpy.create_node("probe")
    ready: list[Any] = []
    probe.create_subscription(Empty, topics.RECORDER_READY, ready.append, LATCHED_QOS)
    ex = make_executor("single")
    ex.add_node(rec)
    ex.add_node(probe)
    loop = [(PlantState, topics.STATE), (EsoEstimate, topics.ESTIMATE), (ControlCommand, topics.COMMAND),
            (ConstraintStatus, topics.STATUS)]
    if supervised:  # the supervisor's stop is waited for as well, else a trip can beat its match
        loop.append((String, topics.STOP))
    pubs = []
    try:
        for cls, topic in loop:  # one topic after another gets its publisher, the last after the warning
            end = time.monotonic() + (0.3 if (cls, topic) != loop[-1] else READY_WARN_S)
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)
            assert not ready, f"ready before {topic} had a publisher"
            pubs.append(probe.create_publisher(cls, topic, STOP_QOS if topic == topics.STOP else STACK_QOS))
        _spin_until(ex, lambda: bool(ready))
        assert rec.ready_told  # it had warned, and looked less often since
        # the reader's side of each match, which a best-effort reader needs to take a sample
        assert all(rec.subs[t].get_publisher_count() >= 1 for _, t in loop)
    finally:
        ex.shutdown()
        rec.destroy_node()
        probe.destroy_node()


def test_the_plant_starts_the_loop_only_once_the_recorder_is_ready(
        ros_context: Callable[[Path, list[str]], None]) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Empty

    from plant_sim.plant_node import PlantSimNode
    from sccdc_controller.nodes.common import LATCHED_QOS, make_executor

    ros_context(EXAMPLES / "example2.yaml", ["lockstep.wait:=true", "lockstep.recorder:=true",
                                             "sources.expected_publishers:=0"])
    plant = PlantSimNode()
    stand_in = rclpy.create_node("stand_in")  # the ESO, the controller and the recorder, as writers count them
    states: list[int] = []
    for _ in range(3):
        stand_in.create_subscription(PlantState, topics.STATE, lambda m: states.append(m.seq), STACK_QOS)
    stand_in.create_subscription(Clock, topics.CLOCK, lambda m: None, STACK_QOS)
    stand_in.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: None, STACK_QOS)
    ex = make_executor("single")
    ex.add_node(plant)
    ex.add_node(stand_in)
    try:
        _spin_until(ex, lambda: plant.state_pub.get_subscription_count() >= 3)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        assert not states and not plant.started  # every writer matched, the recorder silent
        stand_in.create_publisher(Empty, topics.RECORDER_READY, LATCHED_QOS).publish(Empty())
        _spin_until(ex, lambda: bool(states))
        assert states[0] == 0 and plant.started
    finally:
        ex.shutdown()
        plant.destroy_node()
        stand_in.destroy_node()


@pytest.mark.parametrize("node_name", ["plant", "controller"])
def test_the_plant_and_the_controller_act_only_once_the_supervisors_stop_can_reach_them(
        node_name: str, ros_context: Callable[[Path, list[str]], None]) -> None:
    from std_msgs.msg import String

    from plant_sim.plant_node import PlantSimNode
    from sccdc_controller.nodes.common import STOP_QOS, make_executor
    from sccdc_controller.nodes.controller_node import ControllerNode

    ros_context(EXAMPLES / "example2.yaml", ["lockstep.wait:=true", "lockstep.recorder:=false",
                                             "supervisor.enabled:=true", "sources.expected_publishers:=0"])
    node: Any = PlantSimNode() if node_name == "plant" else ControllerNode()
    stand_in = rclpy.create_node("stand_in")  # every other reader the node's publishers wait for
    if node_name == "plant":
        for _ in range(3):  # the ESO, the controller and the supervisor
            stand_in.create_subscription(PlantState, topics.STATE, lambda m: None, STACK_QOS)
        writers = [node.state_pub]
    else:
        stand_in.create_subscription(ControlCommand, topics.COMMAND, lambda m: None, STACK_QOS)  # the plant
        writers = [node.cmd_pub]
    ex = make_executor("single")
    ex.add_node(node)
    ex.add_node(stand_in)
    try:
        _spin_until(ex, lambda: all(w.get_subscription_count() >= 1 for w in writers)
                    and (node_name == "controller" or node.state_pub.get_subscription_count() >= 3))
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        assert not node.match.check()  # every writer matched, and no supervisor yet
        if node_name == "plant":
            assert not node.started
        stand_in.create_publisher(String, topics.STOP, STOP_QOS)
        _spin_until(ex, node.match.check)
        assert node.stop_sub.get_publisher_count() == 1
        if node_name == "plant":
            _spin_until(ex, lambda: node.started)
    finally:
        ex.shutdown()
        node.destroy_node()
        stand_in.destroy_node()


def test_the_cdr_writer_gives_the_wire_layout_that_rosbags_and_rclpy_decode_back_to_the_message() -> None:
    from hypothesis import given, settings
    from hypothesis import strategies as st
    from rosgraph_msgs.msg import Clock

    from sccdc_controller.nodes import cdr
    from sccdc_msgs.msg import ConstraintStatus

    store = bags.writer_typestore()
    types = {PlantState: "sccdc_msgs/msg/PlantState", EsoEstimate: "sccdc_msgs/msg/EsoEstimate",
             ControlCommand: "sccdc_msgs/msg/ControlCommand", ConstraintStatus: "sccdc_msgs/msg/ConstraintStatus",
             Clock: "rosgraph_msgs/msg/Clock"}

    def same(msg: Any, data: bytes) -> None:
        assert deserialize_message(data, type(msg)) == msg
        # rosbags checks the size to the byte: the layout, padding included, is the wire's
        back = store.deserialize_cdr(data, types[type(msg)])
        for field in type(msg).get_fields_and_field_types():
            if field not in ("header", "clock"):
                assert np.array_equal(np.asarray(getattr(back, field)), np.asarray(getattr(msg, field))), field

    # the wire's own bytes: every loop message of the golden bags, re-encoded, has their length
    for name in ("example1_sccdc", "example2_fnrcdc"):
        for topic, msgtype, _ns, data in bags.raw_messages(GOLDEN / name):
            cls = next((c for c, t in types.items() if t == msgtype), None)
            if cls is not None:
                msg = deserialize_message(bytes(data), cls)
                out = cdr.encode(msg)
                assert len(out) == len(data), topic
                same(msg, out)

    floats = st.floats(allow_nan=False, width=64)
    arrays = st.lists(floats, max_size=5)
    texts = st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"), max_size=12)

    @settings(max_examples=200, deadline=None)
    @given(frame=texts, text=texts, failure=texts, seq=st.integers(0, 2**64 - 1), a=arrays, b=arrays, c=arrays,
           d=arrays, u=floats, flags=st.tuples(st.booleans(), st.booleans()), sec=st.integers(-2**31, 2**31 - 1),
           nsec=st.integers(0, 999_999_999))
    def check(frame: str, text: str, failure: str, seq: int, a: list[float], b: list[float], c: list[float],
              d: list[float], u: float, flags: tuple[bool, bool], sec: int, nsec: int) -> None:
        for msg in (PlantState(seq=seq, x=a, x_true=b, delta=c, u_applied=u),
                    ControlCommand(seq=seq, state_seq=seq // 2, u=u),
                    EsoEstimate(seq=seq, state_seq=seq // 3, q=a, xe_hat=b, q_next=c, q_next_du=d),
                    ConstraintStatus(seq=seq, state_seq=1, controller=text, u=u, z=a, barrier=b, margin=c, blf=u,
                                     feasible=flags[0], violation=flags[1], failure=failure)):
            msg.header.frame_id = frame
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            same(msg, cdr.encode(msg))
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = sec, nsec
        assert deserialize_message(cdr.encode(clock), Clock) == clock

    check()


def test_a_tapped_publisher_hands_its_readers_here_the_bytes_a_subscriber_receives_and_the_message(
        ros_context: Callable[[Path, list[str]], None]) -> None:
    from sccdc_controller.nodes import common

    ros_context(EXAMPLES / "example1.yaml", [])
    node = rclpy.create_node("tapped")
    tap = common.Tap(["recorder", "plant"])
    assert tap.recorded == {topics.STATE, topics.CLOCK}  # the plant's: the ESO and controller publish elsewhere
    by_call: list[tuple[bytes, Any]] = []
    by_dds: list[bytes] = []
    tap.add_reader(topics.STATE, lambda data, msg: by_call.append((data, msg)))
    pub = common.TappedPublisher(node.create_publisher(PlantState, topics.STATE, STACK_QOS), tap.readers[topics.STATE])
    node.create_subscription(PlantState, topics.STATE, by_dds.append, STACK_QOS, raw=True)
    ex = common.make_executor("single")
    ex.add_node(node)
    _spin_until(ex, lambda: pub.pub.get_subscription_count() >= 1)
    assert pub.get_subscription_count() == 2  # the recorder's copy by call stands for its subscription
    msg = PlantState(seq=7, x=[0.5, -1.0], delta=[0.0, 2.0], u_applied=0.25)
    pub.publish(msg)
    _spin_until(ex, lambda: bool(by_dds))
    assert by_call == [(by_dds[0], msg)] and by_call[0][1] is msg
    assert deserialize_message(by_dds[0], PlantState) == msg
    node.destroy_node()


@pytest.mark.parametrize(("nodes", "sets", "by_call"), [
    (["plant", "eso", "controller"], [], {topics.STATE, topics.COMMAND}),
    (["recorder", "plant", "eso", "controller"], [], {topics.STATE, topics.COMMAND}),
    # real time: the controller's watchdog takes the state's deadline and liveliness events
    (["plant", "eso", "controller"], ["timing.mode=realtime"], set()),
    (["plant", "eso", "controller"], ["compose.handoff=false"], set()),
    # the supervisor's check of a sample must come before the plant's next step
    (["plant", "eso", "controller"], ["supervisor.enabled=true"], set()),
    # the plant apart (a robot's control process): only DDS reaches it
    (["eso", "controller"], [], set()),
    (["plant", "eso", "controller"], ["interface.command=float64_multi_array"], {topics.STATE}),
])
def test_a_tap_hands_state_and_command_by_call_only_in_lockstep_between_the_loops_nodes_of_one_process(
        nodes: list[str], sets: list[str], by_call: set[str]) -> None:
    from sccdc_controller.nodes import common

    cfg = cfgmod.load(EXAMPLES / "example1.yaml", ["compose.handoff=true", *sets])
    tap = common.Tap(nodes)
    assert {t for t in (topics.STATE, topics.COMMAND, topics.ESTIMATE, topics.CLOCK, topics.STATUS)
            if tap.by_call(t, cfg)} == by_call


def test_a_composed_lockstep_loop_takes_state_and_command_by_call_without_recursing_and_equals_offline(
        ros_context: Callable[[Path, list[str]], None]) -> None:
    from plant_sim.plant_node import PlantSimNode
    from sccdc_controller.nodes import common
    from sccdc_controller.nodes.controller_node import ControllerNode
    from sccdc_controller.nodes.eso_node import EsoNode
    from sccdc_controller.nodes.handoff import Handoff

    duration_s = 0.003
    ros_context(EXAMPLES / "example1.yaml", ["compose.handoff:=true", "lockstep.recorder:=false",
                                             f"duration_s:={duration_s}"])
    tap, link = common.Tap(["eso", "controller", "plant"]), Handoff()
    eso, controller = EsoNode(handoff=link, tap=tap), ControllerNode(handoff=link, tap=tap)
    plant = PlantSimNode(tap=tap)
    nodes = (eso, controller, plant)
    ex = common.make_executor("events")
    try:
        subscribed = {sub.topic_name for node in nodes for sub in node.subscriptions}
        assert not subscribed & {"/plant/state", "/controller/command"}, subscribed
        publishing = [False]
        inside: list[int] = []
        publish_sample, on_command = plant.publish_sample, plant.on_command_handed

        def watched_publish() -> Any:
            publishing[0] = True
            try:
                return publish_sample()
            finally:
                publishing[0] = False

        def watched_command(cmd: Any) -> None:
            if publishing[0]:
                inside.append(plant.plant.k)
            on_command(cmd)

        plant.publish_sample = watched_publish  # type: ignore[method-assign]
        plant.tap.readers[topics.COMMAND][0].call = watched_command  # type: ignore[union-attr]
        for node in nodes:
            ex.add_node(node)
        _spin_until(ex, lambda: plant.done)
        assert inside == []  # each command taken after its sample's call returned: no recursion
        # and the executor is served between batches: not one callback for the whole run
        soon = plant.tap.readers[topics.COMMAND][0]  # type: ignore[union-attr]
        assert soon.passes >= plant.plant.k / common.CALL_BATCH
        cfg = cfgmod.load(EXAMPLES / "example1.yaml", [f"duration_s={duration_s}"])
        offline = simulate(build_loop(cfg, cfg.controller.law))
        assert plant.plant.k == offline.x.shape[0] - 1
        np.testing.assert_array_equal(np.asarray(plant.plant.x), offline.x[-1])
    finally:
        ex.shutdown()
        for node in nodes:
            node.destroy_node()


_SLOW_READER = """
import sys, time, rclpy
from sccdc_controller.nodes import common
from sccdc_msgs.msg import PlantState
rclpy.init(); node = rclpy.create_node("slow_reader"); got = [0]
node.create_subscription(PlantState, "slow/state", lambda d: got.__setitem__(0, got[0] + 1), common.STACK_QOS,
                         raw=True)
ex = common.make_executor("events"); ex.add_node(node)
while got[0] == 0: ex.spin_once(timeout_sec=0.01)
time.sleep(1.5)  # busy elsewhere: its history fills, and the writer has to wait
end = time.monotonic() + 60
while got[0] < int(sys.argv[1]) and time.monotonic() < end: ex.spin_once(timeout_sec=0.05)
print("READ", got[0], flush=True)
"""


def test_a_loop_publisher_waits_for_a_slow_reliable_reader_and_it_loses_nothing() -> None:
    from builtin_interfaces.msg import Time

    from sccdc_controller.nodes import common

    n = 20_000  # more than the reader's history holds (rclpy's publish failed after 100 ms blocked)
    reader = subprocess.Popen([sys.executable, "-c", _SLOW_READER, str(n)], stdout=subprocess.PIPE, text=True)
    rclpy.init()
    try:
        node = rclpy.create_node("blocked_writer")
        pub = common.TappedPublisher(node.create_publisher(PlantState, "slow/state", STACK_QOS), [])
        end = time.monotonic() + 30
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < end, "the reader did not match"
            time.sleep(0.01)
        stamp = Time(sec=0, nanosec=0)
        for k in range(n):
            pub.publish(common.StateOut(stamp, k, (0.0, 1.0), (), (0.0, 0.0), 0.0))
        out = reader.communicate(timeout=90)[0]
        assert f"READ {n}" in out, out
    finally:
        if reader.poll() is None:
            reader.kill()
        rclpy.try_shutdown()


def _light_cases() -> tuple[Any, list[tuple[Any, Any]]]:
    """A stamp, and the nodes' light messages each with the rosidl message of the same fields."""
    from builtin_interfaces.msg import Time

    from sccdc_controller.nodes import common
    from sccdc_msgs.msg import ConstraintStatus

    stamp = Time(sec=12, nanosec=345_678_901)
    return stamp, [
        (common.StateOut(stamp, 7, (0.5, -1.0), (), (0.0, 2.0), 0.25),
         PlantState(seq=7, x=[0.5, -1.0], x_true=[], delta=[0.0, 2.0], u_applied=0.25)),
        (common.StateOut(stamp, 8, (0.5, -1.0, 3.0), (0.4, -1.1, 2.9), (), -3.5),
         PlantState(seq=8, x=[0.5, -1.0, 3.0], x_true=[0.4, -1.1, 2.9], delta=[], u_applied=-3.5)),
        (common.EstimateOut(stamp, 3, 9, (0.1, 0.2, 0.3, 0.4), (0.2, 0.4), (0.1, 0.2, 0.3, 0.4), (0.0, 0.0, 0.0, 1e-5)),
         EsoEstimate(seq=3, state_seq=9, q=[0.1, 0.2, 0.3, 0.4], xe_hat=[0.2, 0.4], q_next=[0.1, 0.2, 0.3, 0.4],
                     q_next_du=[0.0, 0.0, 0.0, 1e-5])),
        (common.CommandOut(stamp, 4, 9, -12.5), ControlCommand(seq=4, state_seq=9, u=-12.5)),
        (common.StatusOut(stamp, 4, 9, "sccdc", 1.5, (0.1, -0.2), (), (0.3, 0.4), 0.02, True, False, ""),
         ConstraintStatus(seq=4, state_seq=9, controller="sccdc", u=1.5, z=[0.1, -0.2], barrier=[], margin=[0.3, 0.4],
                          blf=0.02, feasible=True, violation=False, failure="")),
        (common.StatusOut(stamp, 5, 10, "safe-hold", math.nan, (), (0.5,), (0.1,), 0.0, False, True, "a failure, é"),
         ConstraintStatus(seq=5, state_seq=10, controller="safe-hold", u=math.nan, z=[], barrier=[0.5], margin=[0.1],
                          blf=0.0, feasible=False, violation=True, failure="a failure, é")),
    ]


def test_the_nodes_light_messages_go_on_the_wire_as_the_rosidl_messages_of_the_same_fields() -> None:
    from rosgraph_msgs.msg import Clock

    from sccdc_controller.nodes import cdr, common

    stamp, cases = _light_cases()
    for light, ros in cases:
        ros.header.stamp = stamp
        data = cdr.encode(light)
        assert data == cdr.encode(ros), type(ros).__name__
        back = deserialize_message(data, type(ros))
        for name in ros.get_fields_and_field_types():  # NaN != NaN: compared as bytes of the reader's values
            assert repr(getattr(back, name)) == repr(getattr(ros, name)), (type(ros).__name__, name)
    clock = cdr.encode(common.ClockOut(stamp))
    assert clock == cdr.encode(Clock(clock=stamp)) and deserialize_message(clock, Clock).clock == stamp


def test_a_reader_by_call_reads_of_the_handed_message_what_a_subscriber_reads_of_its_bytes() -> None:
    from sccdc_controller.nodes import cdr, common
    from sccdc_controller.nodes.recorder_node import handed_fields, read_fields

    stamp, cases = _light_cases()
    topic_of = {"PlantState": topics.STATE, "EsoEstimate": topics.ESTIMATE, "ControlCommand": topics.COMMAND,
                "ConstraintStatus": topics.STATUS}
    for light, _ in [*cases, (common.ClockOut(stamp), None)]:
        data = cdr.encode(light)
        topic = topic_of.get(light.KIND, topics.CLOCK)
        for audited in (True, False):  # False: a topic of the bag outside the loop's audit
            got, want = handed_fields(topic, light, audited), read_fields(topic, data, audited)
            assert got == want and all(type(g) is type(w) for g, w in zip(got, want, strict=True)), light.KIND
        if topic == topics.STATE:
            # the recorder's divergence watch, and the ESO's input (the gate's fields, stamp, number)
            assert tuple(light.x_true or light.x) == cdr.plant_truth(data)
            sample = common.StateSample(data)
            assert common.state_fields(light) == common.state_fields(sample)
            assert (common.stamp_ns(light), light.seq) == (common.stamp_ns(sample), sample.seq)
        if topic == topics.COMMAND:  # the plant's input
            assert (common.stamp_ns(light), light.seq, light.state_seq, light.u) == cdr.command(data)


def test_the_cdr_readers_find_the_fields_rclpy_serialized() -> None:
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from sccdc_controller.nodes import cdr, common
    from sccdc_msgs.msg import ConstraintStatus

    floats = st.floats(allow_nan=False, width=64)
    arrays = st.lists(floats, max_size=4)
    texts = st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"), max_size=12)

    @settings(max_examples=300, deadline=None)
    @given(frame=texts, controller=texts, failure=texts, z=arrays, barrier=arrays, margin=arrays,
           flags=st.tuples(st.booleans(), st.booleans()))
    def check_status(frame: str, controller: str, failure: str, z: list[float], barrier: list[float],
                     margin: list[float], flags: tuple[bool, bool]) -> None:
        msg = ConstraintStatus(seq=3, state_seq=2, controller=controller, u=0.5, z=z, barrier=barrier, margin=margin,
                               blf=0.25, feasible=flags[0], violation=flags[1], failure=failure)
        msg.header.frame_id = frame
        data = serialize_message(msg)
        assert cdr.stamp_and_seqs(data)[1:] == (3, 2)
        assert cdr.status_failure(data) == failure

    check_status()

    @settings(max_examples=300, deadline=None)
    @given(frame=st.text(max_size=9), seq=st.integers(0, 2**64 - 1), x=st.lists(floats, max_size=6),
           noisy=st.booleans(), delta=st.lists(floats, max_size=3), u=floats,
           stamp=st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1)))
    def check(frame: str, seq: int, x: list[float], noisy: bool, delta: list[float], u: float,
              stamp: tuple[int, int]) -> None:
        msg = PlantState(seq=seq, x=x, x_true=[v + 1.0 for v in x] if noisy else [], delta=delta, u_applied=u)
        msg.header.frame_id = frame
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        data = serialize_message(msg)
        want = tuple(msg.x_true) if len(msg.x_true) else tuple(msg.x)
        assert cdr.plant_truth(data) == want
        # the ESO's and the controller's state input, against rclpy's own reading of the bytes
        got, ref = common.StateSample(data), deserialize_message(data, PlantState)
        assert common.stamp_ns(got) == common.stamp_ns(ref) and got.seq == ref.seq and got.u_applied == ref.u_applied
        assert (got.x, got.x_true, got.delta) == (tuple(ref.x), tuple(ref.x_true), tuple(ref.delta))
        assert common.state_fields(got) == common.state_fields(ref)

    check()

    # the controller's estimate input and the plant's command input, read without message objects
    @settings(max_examples=300, deadline=None)
    @given(frame=st.text(max_size=9), seqs=st.tuples(st.integers(0, 2**64 - 1), st.integers(0, 2**64 - 1)),
           stamp=st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 999_999_999)),
           parts=st.tuples(arrays, arrays, arrays, arrays), u=floats)
    def check_inputs(frame: str, seqs: tuple[int, int], stamp: tuple[int, int],
                     parts: tuple[list[float], ...], u: float) -> None:
        est = EsoEstimate(seq=seqs[0], state_seq=seqs[1], q=parts[0], xe_hat=parts[1], q_next=parts[2],
                          q_next_du=parts[3])
        cmd = ControlCommand(seq=seqs[0], state_seq=seqs[1], u=u)
        stamp_ns = stamp[0] * 10**9 + stamp[1]
        for m in (est, cmd):
            m.header.frame_id = frame
            m.header.stamp.sec, m.header.stamp.nanosec = stamp
        assert cdr.estimate(serialize_message(est)) == (stamp_ns, *seqs, *(tuple(p) for p in parts))
        assert cdr.command(serialize_message(cmd)) == (stamp_ns, *seqs, u)

    check_inputs()


def test_a_process_whose_teardown_hangs_keeps_the_exit_code_it_decided_and_one_that_said_nothing_does_not(
        capsys: pytest.CaptureFixture[str]) -> None:
    from sccdc_controller.core.errors import EXIT_CUT, EXIT_MARK

    # as a node whose rclpy teardown hangs after its verdict is out: SIGINT ignored
    hang = ("import signal, sys, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "print({!r}, flush=True); time.sleep(60)")
    stack = runner.ProcessGroup(quiet=True)
    stack.start("decided", [sys.executable, "-c", hang.format(f"{EXIT_MARK} 1")], dict(os.environ))
    stack.start("silent", [sys.executable, "-c", hang.format("starting")], dict(os.environ))
    time.sleep(1.0)  # both are past their print
    codes = stack.stop(grace_s=0.5)
    assert codes == {"decided": 1, "silent": -9}
    err = capsys.readouterr().err
    assert "[decided] had decided exit code 1 before its teardown hung; kept" in err
    assert "[silent] did not stop within 0.5 s" in err
    # one that ended itself, as app.ExitWatch ends a hung teardown, past the middleware's
    # clean-up: the shared memory it left is cleaned, as after a kill
    alone = runner.ProcessGroup(quiet=True)
    alone.start("cut", [sys.executable, "-c", f"print({EXIT_MARK + ' 0'!r}); print({EXIT_CUT!r})"],
                dict(os.environ))
    time.sleep(1.0)
    assert alone.stop(grace_s=0.5) == {"cut": 0} and alone.cut == {"cut"}
    assert "[sccdc] fastdds shm clean" in capsys.readouterr().err


# a process at the end of its teardown, as ExitWatch sees it: armed, then hung (asleep, or in
# C code that holds the GIL: catastrophic backtracking in re), or over and disarmed
_WATCHED = """
import re, sys, time
from sccdc_controller.app import ExitWatch
def hung_in_teardown(how):
    if how == "gil":
        re.match(r"(a+)+$", "a" * 64 + "b")
    time.sleep(60)
watch = ExitWatch("watched", limit_s=0.5)
if sys.argv[2] == "sig":  # armed by SIGTERM, nothing decided yet
    watch.arm("SIGTERM", undecided=143)
else:
    watch.arm("its verdict", None if sys.argv[2] == "-" else int(sys.argv[2]))
print("armed", flush=True)
if sys.argv[1] == "over":
    watch.disarm()
    time.sleep(1.0)
    print("alive", flush=True)
else:
    hung_in_teardown(sys.argv[1])
"""


def _watched(tmp_path: Path, how: str, code: str) -> subprocess.Popen[str]:
    env = dict(os.environ, SCCDC_CACHE_DIR=str(tmp_path))
    return subprocess.Popen([sys.executable, "-c", _WATCHED, how, code], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_a_process_hung_in_its_teardown_ends_itself_with_its_verdict_and_leaves_every_threads_stack(
        tmp_path: Path) -> None:
    from sccdc_controller.core.errors import EXIT_CUT, EXIT_INTERNAL

    for code, expected in (("0", 0), ("1", 1), ("-", EXIT_INTERNAL), ("sig", 143)):
        proc = _watched(tmp_path, "asleep", code)
        out, err = proc.communicate(timeout=30)  # asleep for 60 s, were it not for the watch
        assert proc.returncode == expected, err
        assert out.split() == ["armed", EXIT_CUT]
        lines = err.splitlines()
        reason = "SIGTERM" if code == "sig" else "its verdict"
        assert len(lines) == 1 and f"watched: teardown error: did not end 0.5 s after {reason}" in lines[0]
        assert "Traceback" not in err
        saved = Path(lines[0].split("saved to ")[1].split(";")[0])
        assert saved.parent == tmp_path / "crashes" and "hung_in_teardown" in saved.read_text()


def test_a_teardown_hung_holding_the_gil_still_leaves_its_stacks_for_the_launchers_kill(tmp_path: Path) -> None:
    proc = _watched(tmp_path, "gil", "0")
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "armed\n"
        deadline = time.monotonic() + 20
        saved: list[Path] = []
        while time.monotonic() < deadline and not any("hung_in_teardown" in f.read_text() for f in saved):
            time.sleep(0.2)
            saved = list((tmp_path / "crashes").glob(f"watched-*-{proc.pid}-stacks.txt"))
        assert saved and "hung_in_teardown" in saved[0].read_text()
        assert proc.poll() is None  # the GIL is held: only faulthandler's thread could act
    finally:
        proc.kill()
        proc.communicate()


def test_a_teardown_that_ends_in_time_is_left_alone_and_leaves_no_file(tmp_path: Path) -> None:
    proc = _watched(tmp_path, "over", "1")
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and out.split() == ["armed", "alive"] and not err
    assert not list((tmp_path / "crashes").glob("*"))


def test_a_run_that_diverges_over_ros_ends_where_offline_does_and_exits_1(tmp_path: Path) -> None:
    config = str(ROOT / "bench" / "plants" / "flexjoint.yaml")
    # an unstable baseline (tests/test_verdicts.py); u_max large, since ROS cannot unset it
    sets = ["sccdc.b=[1e-9,1e-8,1e-6,1e-7]", "sccdc.k=[8,8,8,8]", "plant.u_max=1e12", "reference.fade_s=1",
            "duration_s=5"]
    offline = simulate(build_loop(cfgmod.load(config, sets), "rfc"))
    assert offline.diverged is not None
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "sccdc_controller.cli", "run", config, "--controller", "rfc",
                           *cfgmod.set_args(sets), "--out", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=300, check=False)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 1, text[-3000:]
    assert "no progress" not in text and "Traceback" not in text
    m = json.loads((out / "metrics.json").read_text())
    assert m["diverged"] == offline.diverged, (m["diverged"], offline.diverged)
    bag = out / "bag"
    assert json.loads((bag / "run.json").read_text())["ended"] == "diverged"
    k = json.loads((bag / "recording.json").read_text())["diverged"]["sample"]
    # the criterion, independently: the first recorded state beyond 1000 k_ci
    k_c = cfgmod.load(config, sets).plant.k_c
    states = {msg.seq: np.asarray(msg.x_true if len(msg.x_true) else msg.x) for msg in _recorded(bag, "/plant/state")}
    beyond = [seq for seq in sorted(states) if np.any(np.abs(states[seq]) > 1e3 * np.asarray(k_c))]
    assert beyond[0] == k == round(offline.diverged["t"] / 1e-3)


def test_a_node_asked_for_the_handoff_without_its_partner_refuses_to_start_naming_the_parameter() -> None:
    from ament_index_python.packages import get_package_prefix

    for exe in ("eso_node", "controller_node"):
        path = Path(get_package_prefix("sccdc_controller")) / "lib" / "sccdc_controller" / exe
        proc = subprocess.run([str(path), "--ros-args", "--params-file", str(EXAMPLES / "example1.yaml"),
                               "-p", "compose.handoff:=true"], capture_output=True, text=True, timeout=60, check=False)
        assert proc.returncode == 2, proc.stderr[-2000:]
        assert "compose.handoff = true" in proc.stderr and "valid here: false" in proc.stderr
        assert "Traceback" not in proc.stderr + proc.stdout
    from sccdc_controller.core.errors import InputError

    with pytest.raises(InputError, match="--compose eso,planet"):
        runner.process_groups(False, ("eso", "planet"))


def test_scheduling_pins_every_thread_of_a_process_to_its_role_cpu_and_refuses_a_cpu_it_may_not_use() -> None:
    import os
    import threading
    from types import SimpleNamespace

    from sccdc_controller.core.errors import ConfigError
    from sccdc_controller.nodes.common import apply_scheduling

    before = os.sched_getaffinity(0)
    cpu = min(before)
    logs: list[str] = []
    release = threading.Event()
    other = threading.Thread(target=release.wait)  # stands for a DDS thread, started before
    other.start()
    assert other.native_id is not None
    node = SimpleNamespace(ROLE="control", cfg=cfgmod.load(EXAMPLES / "example1.yaml", [f"realtime.cpu_control={cpu}"]),
                           get_logger=lambda: SimpleNamespace(info=logs.append))
    try:
        assert apply_scheduling([node]).startswith(f"pinned to CPU {cpu}")  # type: ignore[list-item]
        assert os.sched_getaffinity(0) == {cpu} and os.sched_getaffinity(other.native_id) == {cpu} and logs
    finally:
        for tid in map(int, os.listdir("/proc/self/task")):
            os.sched_setaffinity(tid, before)
        release.set()
        other.join()
    bad = SimpleNamespace(ROLE="plant", cfg=cfgmod.load(EXAMPLES / "example1.yaml", ["realtime.cpu_plant=4095"]),
                          get_logger=lambda: SimpleNamespace(info=logs.append))
    with pytest.raises(ConfigError, match=r"realtime\.cpu_plant = 4095: this process may run on CPUs"):
        apply_scheduling([bad])  # type: ignore[list-item]
    assert os.sched_getaffinity(0) == before


def test_a_node_at_sched_fifo_runs_only_its_loop_thread_at_its_priority_and_every_other_thread_one_below() -> None:
    # the threads the middleware and the executor make later too: one made at the loop's
    # priority could keep the CPU from the DDS threads the loop waits for
    prio = 10
    group = runner.ProcessGroup(quiet=True)
    argv = [str(runner.executable(*runner.EXECUTABLES["plant"])), *runner.ros_args(
        str(EXAMPLES / "example2.yaml"), ["timing.mode=realtime", f"realtime.fifo_priority={prio}"], {})]
    proc = group.start("plant", argv, dict(os.environ))
    try:
        deadline = time.monotonic() + 30.0
        while not any("SCHED_FIFO priority" in line for line in group.log):
            if proc.popen.poll() == 2 and any("not permitted" in line for line in group.log):
                pytest.skip("SCHED_FIFO is not permitted for this user")
            assert time.monotonic() < deadline and proc.popen.poll() is None, "\n".join(group.log)
            time.sleep(0.05)
        time.sleep(1.0)  # its loop spinning: waiting for the stack's subscribers, which never come
        prios = {}
        for tid in os.listdir(f"/proc/{proc.popen.pid}/task"):
            with contextlib.suppress(OSError):
                fields = Path(f"/proc/{proc.popen.pid}/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
                prios[int(tid)] = (int(fields[38]), int(fields[37]))  # (policy, rt priority)
    finally:
        group.stop()
    assert prios.pop(proc.popen.pid) == (os.SCHED_FIFO, prio)  # the loop's thread is the main thread
    assert prios and set(prios.values()) == {(os.SCHED_FIFO, prio - 1)}, prios


def test_a_cpu_latency_request_holds_the_kernels_pm_qos_target_until_released_and_is_refused_by_name(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import os
    import struct
    from types import SimpleNamespace

    from sccdc_controller import pmqos
    from sccdc_controller.core.errors import ConfigError
    from sccdc_controller.nodes import common

    def node(role: str, value: int) -> Any:
        return SimpleNamespace(ROLE=role, cfg=cfgmod.load(EXAMPLES / "example1.yaml",
                                                          [f"realtime.cpu_dma_latency_us={value}"]),
                               get_logger=lambda: SimpleNamespace(info=lambda _: None))

    # reading the device gives the kernel's aggregate of every open request (pm_qos_interface)
    def target_us() -> int:
        with open(pmqos.PM_QOS_DEVICE, "rb") as f:
            return int(struct.unpack("=i", f.read(4))[0])

    if os.access(pmqos.PM_QOS_DEVICE, os.W_OK):
        before = target_us()
        try:
            assert "held at 0 us" in common.apply_scheduling([node("control", 0)])
            assert target_us() == 0
        finally:
            pmqos.release_cpu_latency()
        assert target_us() == before
        assert common.apply_scheduling([node("recorder", 0)]) == ""  # the recorder holds none
    missing = tmp_path / "absent"
    monkeypatch.setattr(pmqos, "PM_QOS_DEVICE", str(missing))
    with pytest.raises(ConfigError, match=r"realtime\.cpu_dma_latency_us = 5: .*absent does not exist"):
        common.apply_scheduling([node("plant", 5)])
    missing.write_bytes(b"")
    missing.chmod(0o444)
    if not os.access(missing, os.W_OK):  # root writes any file: the refusal is seen only as a user
        with pytest.raises(ConfigError, match=r"realtime\.cpu_dma_latency_us = 5: writing .* is not permitted"):
            common.apply_scheduling([node("plant", 5)])


def test_sccdc_run_exits_2_in_the_nodes_words_when_the_os_refuses_a_cpu_latency_request(tmp_path: Path) -> None:
    # a mount namespace of the test's own with the device read-only: only a node can find the
    # refusal out, and the run must end as invalid input, not as a failed run
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare(1) for a private mount namespace")
    import shlex

    blocker = tmp_path / "ro"
    blocker.write_bytes(b"")
    cli = shlex.join([sys.executable, "-m", "sccdc_controller.cli", "run", str(EXAMPLES / "example1.yaml"), "--set",
                    "realtime.cpu_dma_latency_us=0", "--duration", "0.05", "--out", str(tmp_path / "out"), "--quiet"])
    proc = subprocess.run(["unshare", "-m", "sh", "-c",
                           f"mount --bind {shlex.quote(str(blocker))} /dev/cpu_dma_latency && "
                           f"mount -o remount,bind,ro /dev/cpu_dma_latency && exec {cli}"],
                          capture_output=True, text=True, timeout=120, check=False)
    text = proc.stdout + proc.stderr
    if "mount" in text and proc.returncode not in (0, 1, 2, 3):
        pytest.skip(f"no private mount here: {text[-300:]}")
    assert proc.returncode == 2, text[-3000:]
    assert "refused its configuration (exit 2): realtime.cpu_dma_latency_us = 0: /dev/cpu_dma_latency" in text


def test_sched_fifo_puts_the_loop_thread_one_level_above_the_other_threads_of_its_process() -> None:
    import os
    import threading
    from types import SimpleNamespace

    from sccdc_controller.core.errors import ConfigError
    from sccdc_controller.nodes.common import apply_scheduling

    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    assert other.native_id is not None
    node = SimpleNamespace(ROLE="plant", cfg=cfgmod.load(EXAMPLES / "example1.yaml", ["realtime.fifo_priority=20"]),
                           get_logger=lambda: SimpleNamespace(info=lambda _: None))
    try:
        try:
            apply_scheduling([node])  # type: ignore[list-item]
        except ConfigError as exc:
            assert "realtime.fifo_priority = 20: SCHED_FIFO is not permitted" in str(exc)
            pytest.skip("SCHED_FIFO not permitted here; the refusal names the parameter")
        assert os.sched_getscheduler(0) == os.SCHED_FIFO and os.sched_getparam(0).sched_priority == 20
        assert os.sched_getscheduler(other.native_id) == os.SCHED_FIFO
        assert os.sched_getparam(other.native_id).sched_priority == 19
    finally:
        for tid in map(int, os.listdir("/proc/self/task")):
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        release.set()
        other.join()


def test_a_thread_made_by_the_loop_thread_after_the_scheduling_is_moved_one_level_below_it() -> None:
    import os
    import threading
    from types import SimpleNamespace

    from sccdc_controller.core.errors import ConfigError
    from sccdc_controller.nodes.common import apply_scheduling, schedule_late_threads

    release = threading.Event()
    older = threading.Thread(target=release.wait)  # stands for a DDS thread
    older.start()
    before = {t for t in map(int, os.listdir("/proc/self/task")) if t != threading.get_native_id()}
    node = SimpleNamespace(ROLE="control", cfg=cfgmod.load(EXAMPLES / "example1.yaml", ["realtime.fifo_priority=20"]),
                           get_logger=lambda: SimpleNamespace(info=lambda _: None))
    late = threading.Thread(target=release.wait)  # stands for the executor's timer thread
    try:
        try:
            apply_scheduling([node])  # type: ignore[list-item]
        except ConfigError:
            pytest.skip("SCHED_FIFO not permitted here")
        late.start()
        assert late.native_id is not None and older.native_id is not None
        # the kernel's rule: a new thread takes its maker's class (the premise of the fix)
        assert os.sched_getscheduler(late.native_id) == os.SCHED_FIFO
        assert os.sched_getparam(late.native_id).sched_priority == 20
        assert "at SCHED_FIFO priority 19" in schedule_late_threads([node], before)  # type: ignore[list-item]
        assert os.sched_getscheduler(late.native_id) == os.SCHED_FIFO
        assert os.sched_getparam(late.native_id).sched_priority == 19
        assert os.sched_getparam(older.native_id).sched_priority == 19 and os.sched_getparam(0).sched_priority == 20
        assert schedule_late_threads([node], before | {late.native_id}) == ""  # nothing new: nothing done
    finally:
        for tid in map(int, os.listdir("/proc/self/task")):
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        release.set()
        older.join()
        if late.is_alive():
            late.join()
