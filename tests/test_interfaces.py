"""Standard interfaces (JointState, Float64MultiArray) and MuJoCo as the true plant."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sccdc_controller import cli
from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.errors import ConfigError
from sccdc_controller.core.interfaces import JointMap, JointStateError, SampleClock, command_data, tag, tagged_seq
from sccdc_controller.core.plant import build_plant_runtime, sampled_plant, truth_of
from sccdc_controller.core.simulate import build_loop, simulate

from conftest import EXAMPLES
from conftest import spin_until as _spin

mujoco = pytest.importorskip("mujoco")
PENDULUM = EXAMPLES / "mujoco_pendulum.yaml"
FLEX = EXAMPLES / "mujoco_flexjoint.yaml"


# ------------------------------------------------------------------------------------
# the map and the sample numbers (pure)
# ------------------------------------------------------------------------------------
def test_joint_map_reads_states_by_joint_name_and_field_with_their_scale() -> None:
    m = JointMap(("link", "link", "motor", "motor"), ("position", "velocity", "position", "velocity"),
                 (1.0, 2.0, 0.5, 1.0))
    # a broadcaster's order is its own: the map goes by name
    x = m.read(["motor", "wrist", "link"], [3.0, 9.0, 1.0], [4.0, 9.0, 2.0], [])
    assert x == (1.0, 4.0, 1.5, 4.0)
    with pytest.raises(JointStateError, match="'link' is not in the message"):
        m.read(["motor"], [3.0], [4.0], [])
    with pytest.raises(JointStateError, match="0 velocity values for 2 joints"):
        m.read(["motor", "link"], [3.0, 1.0], [], [])
    # the published fields read back as the very state the sampled plant reports
    fields = m.field_values((0.1, 0.3, 0.7, 1e-3))
    assert m.read(["link", "motor"], [fields[("link", "position")], fields[("motor", "position")]],
                  [fields[("link", "velocity")], fields[("motor", "velocity")]], []) == m.round_trip(
        (0.1, 0.3, 0.7, 1e-3))


def test_sample_numbers_come_from_lockstep_stamps_and_count_distinct_real_time_stamps() -> None:
    lock = SampleClock(1e-3, lockstep=True)
    assert [lock.seq(k * 1_000_000) for k in (0, 1, 7, 7, 1000)] == [0, 1, 7, 7, 1000]
    rt = SampleClock(1e-3, lockstep=False)
    stamps = [5_000_100, 5_000_100, 5_990_000, 7_020_000, 6_000_000]  # a repeat, jitter, a late one
    assert [rt.seq(s) for s in stamps] == [0, 0, 1, 2, 1]


def test_a_command_names_its_sample_where_a_forward_controller_does_not_look() -> None:
    assert tagged_seq(tag(12345)) == 12345
    assert tagged_seq("") is None and tagged_seq("joints") is None and tagged_seq("sccdc sample -1") is None
    assert command_data(2.5, 3, 1) == [0.0, 2.5, 0.0]


# ------------------------------------------------------------------------------------
# MuJoCo as the truth
# ------------------------------------------------------------------------------------
def _raw(path: Path) -> tuple[Any, Any]:
    model = mujoco.MjModel.from_xml_path(str(path))
    return model, mujoco.MjData(model)


def test_mujoco_plant_steps_exactly_as_mujoco_itself_with_input_and_disturbance() -> None:
    cfg = cfgmod.load(PENDULUM, ["plant.x0=[0.3, -0.2]"])
    plant = sampled_plant(cfg, build_plant_runtime(cfg))
    model, data = _raw(EXAMPLES / "models" / "pendulum.xml")
    data.qpos[0], data.qvel[0] = 0.3, -0.2
    mujoco.mj_forward(model, data)
    sub = round(cfg.dt_s / model.opt.timestep)
    A, w = cfg.plant.constants["A"], cfg.plant.constants["w"]
    for k in range(300):
        u = 0.8 * math.sin(0.01 * k)
        plant.advance(u)
        data.ctrl[0] = u
        for s in range(sub):
            t = k * cfg.dt_s + s * model.opt.timestep
            data.qfrc_applied[0] = A * math.sin(w * t) * data.M[model.dof_Madr[0]]
            mujoco.mj_step(model, data)
        assert plant.x_true == (float(data.qpos[0]), float(data.qvel[0]))


def test_mujoco_pendulum_swings_at_the_frequency_of_its_own_inertia_gravity_and_damping() -> None:
    """Free small oscillation against the closed form of a damped linear pendulum."""
    cfg = cfgmod.load(PENDULUM, ["plant.constants.A=0.0", "plant.x0=[0.01, 0.0]"])
    truth = truth_of(cfg, build_plant_runtime(cfg))
    model, data = _raw(EXAMPLES / "models" / "pendulum.xml")
    mujoco.mj_forward(model, data)
    M = np.zeros((1, 1))
    mujoco.mj_fullM(model, data, M)
    inertia = float(M[0, 0])
    # gravity torque amplitude from the model's own bias force at a small angle
    data.qpos[0] = 1e-4
    mujoco.mj_forward(model, data)
    k_grav = float(data.qfrc_bias[0]) / math.sin(1e-4)
    c = float(model.dof_damping[0])
    omega_d = math.sqrt(k_grav / inertia - (c / (2 * inertia)) ** 2)
    t, x = [], []
    for k in range(4000):
        truth.step(k * cfg.dt_s, 0.0, cfg.dt_s)
        t.append((k + 1) * cfg.dt_s)
        x.append(truth.state()[0])
    xs = np.array(x)
    up = np.nonzero((xs[:-1] < 0) & (xs[1:] >= 0))[0]
    crossings = [t[i] + (t[i + 1] - t[i]) * (-xs[i]) / (xs[i + 1] - xs[i]) for i in up]
    period = float(np.mean(np.diff(crossings)))
    assert period == pytest.approx(2 * math.pi / omega_d, rel=2e-3)
    decay = xs[up[-1]:].max() / xs[: up[0] + 1].max()
    assert decay < 1.0  # the damping the nominal model does not have


def test_mass_scale_multiplies_every_body_and_only_on_the_mujoco_engine() -> None:
    cfg = cfgmod.load(PENDULUM)
    rt = build_plant_runtime(cfg)
    base = truth_of(cfg, rt)
    heavy = truth_of(cfg, rt, mass_scale=1.2)
    assert heavy.mass() == pytest.approx(1.2 * base.mass(), rel=1e-12)  # type: ignore[attr-defined]
    model_cfg = cfgmod.load(EXAMPLES / "example1.yaml")
    with pytest.raises(ConfigError, match=r"mass scale needs plant\.engine"):
        truth_of(model_cfg, build_plant_runtime(model_cfg), mass_scale=1.2)


def test_the_eso_absorbs_the_model_mismatch_that_flc_cannot(figure: Any) -> None:
    cfg = cfgmod.load(PENDULUM, ["duration_s=6.0"])
    errors = {}
    for law in ("sccdc", "flc"):
        res = simulate(build_loop(cfg, law))
        doc = res.document("x", True)
        assert doc["ok"] and res.metrics.violation_total == 0
        errors[law] = doc["tracking_error"]["max_abs_steady"]
    figure("mujoco_pendulum_sccdc_vs_flc", errors, f"MuJoCo pendulum, steady max |e|: SCCDC {errors['sccdc']:.3g}, "
                                                  f"FLC {errors['flc']:.3g}")
    assert errors["sccdc"] < errors["flc"] / 5


# ------------------------------------------------------------------------------------
# bad input: clear errors, exit code 2
# ------------------------------------------------------------------------------------
def _model_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "models" / "m.xml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(("sets", "make_model", "words"), [
    (["plant.mjcf=models/missing.xml"], None, "is not a file"),
    (["plant.mjcf=models/m.xml"], "<mujoco><worldbody><body></mujoco>", "not a valid MJCF model"),
    (["interface.joints=[hinge, elbow]"], None, "'elbow' is not a joint of pendulum.xml (its joints: hinge)"),
    (["interface.joints=[hinge]"], None, "interface.joints"),
    (["interface.fields=[position, effort]"], None, "interface.fields[1] = 'effort'"),
    (["plant.u_max=4.0"], None, "ctrlrange [-5, 5] is not +-plant.u_max"),
    (["dt_s=0.0011"], None, "does not divide dt_s"),
    (["plant.delta=[\"0.1\", \"0\"]"], None, "plant.delta[0]"),
    (["plant.actuator=brake"], None, "'brake' is not an actuator"),
    (["interface.command_index=1"], None, "interface.command_index = 1 is not below"),
])
def test_bad_models_and_maps_are_refused_naming_what_is_wrong(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], sets: list[str], make_model: str | None,
        words: str) -> None:
    config = tmp_path / "pendulum.yaml"
    text = PENDULUM.read_text(encoding="utf-8")
    if make_model is not None:
        _model_file(tmp_path, make_model)
    else:
        (tmp_path / "models").mkdir(exist_ok=True)
        (tmp_path / "models" / "pendulum.xml").write_text(
            (EXAMPLES / "models" / "pendulum.xml").read_text(encoding="utf-8"), encoding="utf-8")
    config.write_text(text, encoding="utf-8")
    args = ["simulate", str(config), "--controller", "sccdc", "--out", str(tmp_path / "o")]
    for s in sets:
        args += ["--set", s]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "o" / "series.npz").exists()


# ------------------------------------------------------------------------------------
# over ROS: a hand-written JointState publisher, no MuJoCo, no plant_sim
# ------------------------------------------------------------------------------------
rclpy = pytest.importorskip("rclpy", reason="ROS 2 wheels not importable (run through bin/test)")


@pytest.fixture
def stack(tmp_path: Path) -> Iterator[Callable[..., Any]]:
    """ESO and controller nodes in this process on the pendulum's standard interfaces."""
    made: list[Any] = []

    def make(extra: list[str]) -> Any:
        from sccdc_controller.nodes.controller_node import ControllerNode
        from sccdc_controller.nodes.eso_node import EsoNode

        args = ["test", "--ros-args", "--params-file", str(PENDULUM), "-p", "lockstep.wait:=false"]
        for p in extra:
            args += ["-p", p]
        rclpy.init(args=args)
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor()
        nodes = [EsoNode(), ControllerNode(), rclpy.create_node("robot")]
        for nd in nodes:
            ex.add_node(nd)
        made.extend([ex, *nodes])
        return ex, nodes

    yield make
    for obj in made[1:]:
        obj.destroy_node()
    if made:
        made[0].shutdown()
    rclpy.try_shutdown()


def test_controller_closes_the_loop_on_a_hand_written_joint_state_publisher(stack: Callable[..., Any],
                                                                            figure: Any) -> None:
    """A robot stand-in: integrates the nominal pendulum, publishes JointState, applies Float64MultiArray."""
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from sccdc_controller.nodes.common import STACK_QOS

    ex, (eso, ctrl, robot) = stack(["interface.command_size:=3", "interface.command_index:=1"])
    cfg = cfgmod.load(PENDULUM)
    dt = cfg.dt_s
    inertia, mgl = cfg.plant.constants["I"], cfg.plant.constants["MgL"]
    got: list[Any] = []
    robot.create_subscription(Float64MultiArray, "effort_controller/commands", got.append, STACK_QOS)
    pub = robot.create_publisher(JointState, "joint_states", STACK_QOS)
    _spin(ex, lambda: pub.get_subscription_count() >= 2 and ctrl.cmd_pub.get_subscription_count() >= 2)

    def send(k: int, q: float, qd: float, names: list[str] | None = None, velocity: list[float] | None = None) -> None:
        msg = JointState()
        msg.header.stamp = Time(sec=int(k * dt), nanosec=round((k * dt % 1.0) * 1e9))
        msg.name = names or ["shoulder", "hinge"]  # another joint first: the map goes by name
        msg.position = [9.9, q][-len(msg.name):]
        msg.velocity = velocity if velocity is not None else [9.9, qd][-len(msg.name):]
        pub.publish(msg)

    q, qd = 0.0, 0.0
    steps = 200
    for k in range(steps):
        send(k, q, qd)
        _spin(ex, lambda n=k + 1: len(got) >= n)
        cmd = got[-1]
        assert tagged_seq(cmd.layout.dim[0].label) == k and len(cmd.data) == 3 and cmd.data[0] == cmd.data[2] == 0
        u = float(cmd.data[1])
        for _ in range(10):  # the stand-in's own (Euler) integration, 10 substeps per period
            qdd = (u - mgl * math.sin(q)) / inertia
            q, qd = q + dt / 10 * qd, qd + dt / 10 * qdd
    x1d = 0.5 * math.sin(steps * dt) * (1 - math.exp(-steps * dt / cfg.reference.fade_s)) ** 3
    figure("joint_state_loop", abs(q - x1d), f"hand-written JointState robot: {steps} commands, |e| at the end "
                                             f"{abs(q - x1d):.3g}")
    assert abs(q - x1d) < 0.05
    # unreadable or non-finite samples: rejected, counted, never answered
    before = len(got)
    rejected = ctrl.state_gate.counters.rejected_total
    send(steps, q, qd, names=["shoulder"])  # the mapped joint missing
    send(steps, q, qd, velocity=[])  # the mapped field missing
    send(steps, math.nan, qd)
    # both nodes must have seen all three before the count is read (the ESO may lag the controller)
    _spin(ex, lambda: ctrl.state_gate.counters.rejected_total >= rejected + 3
          and eso.state_gate.counters.rejected_total >= 3)
    for _ in range(50):
        ex.spin_once(timeout_sec=0.01)
    assert len(got) == before
    assert all(math.isfinite(v) for m in got for v in m.data)


def test_a_mujoco_run_over_ros_records_joint_states_and_float64_commands_that_decode(tmp_path: Path) -> None:
    from sccdc_controller import bags, runner

    bag = tmp_path / "bag"
    cfg = cfgmod.load(PENDULUM)
    info = runner.run_stack(str(PENDULUM), "sccdc", 0.05, cfg.dt_s, bag, [], True, quiet=True)
    steps = info["steps"]
    states = [m for _, _, m in bags.messages(bag, ("/plant/state",))]
    joints = [m for _, _, m in bags.messages(bag, ("/joint_states",))]
    commands = [m for _, _, m in bags.messages(bag, ("/effort_controller/commands",))]
    status = [m for _, _, m in bags.messages(bag, ("/controller/status",))]
    assert len(states) == len(joints) == len(commands) == steps + 1
    for st, js in zip(states, joints, strict=True):
        assert list(js.name) == ["hinge"] and (js.position[0], js.velocity[0]) == tuple(st.x)
        assert js.header.stamp.sec == st.header.stamp.sec and js.header.stamp.nanosec == st.header.stamp.nanosec
    for cmd, s in zip(commands, status, strict=True):
        assert tagged_seq(cmd.layout.dim[0].label) == s.state_seq and cmd.data[0] == s.u
    # the applied input a JointState effort reports is the command, one period later
    assert [js.effort[0] for js in joints[1:]] == [float(c.data[0]) for c in commands[:-1]]
    run = json.loads((bag / "run.json").read_text())
    assert run["config"] == str(PENDULUM)


def test_a_real_time_controller_matches_a_broadcasters_joint_states_without_a_deadline(
        stack: Callable[..., Any]) -> None:
    """joint_state_broadcaster offers no deadline: requesting one would leave the topic unmatched."""
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState

    ex, (eso, ctrl, robot) = stack(["timing.mode:=realtime"])
    pub = robot.create_publisher(JointState, "joint_states", 10)  # a default profile: no deadline offered
    msg = JointState(name=["hinge"], position=[0.0], velocity=[0.0])
    msg.header.stamp = Time(sec=1)

    def delivered() -> bool:
        pub.publish(msg)
        return ctrl.state_gate.counters.accepted >= 1 and eso.state_gate.counters.accepted >= 1

    _spin(ex, delivered)
