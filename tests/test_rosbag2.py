"""Bags, launch and packages as stock ROS 2 Jazzy tools take them (checked with code we do not use)."""

from __future__ import annotations

import json
import re
import sqlite3
import subprocess
import sys
import threading
import warnings
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import yaml

from conftest import EXAMPLES, ROOT, realtime_example1

rclpy = pytest.importorskip("rclpy", reason="ROS 2 wheels not importable (run through bin/test)")

from sccdc_controller import analysis, bags, runner  # noqa: E402
from sccdc_controller.core import config as cfgmod  # noqa: E402
from sccdc_controller.core.simulate import build_loop, simulate  # noqa: E402

QOS_KEYS = {"history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
            "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
LOOP = ("/plant/state", "/eso/estimate", "/controller/status")


def _run(tmp_path: Path, config: Path, sets: list[str], *, storage: str = "mcap", composed: bool = True,
         name: str = "bag", namespace: str = "") -> tuple[Path, dict[str, Any]]:
    cfg = cfgmod.load(config, sets)
    bag = tmp_path / name
    info = runner.run_stack(str(config), cfg.controller.law, cfg.duration_s, cfg.dt_s, bag, sets, composed,
                            storage=storage, quiet=True, namespace=namespace)
    return bag, info


@pytest.fixture(scope="module")
def split_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Example 1, 0.15 s in splits of 0.05 s: four closed splits."""
    bag, _ = _run(tmp_path_factory.mktemp("rb"), EXAMPLES / "example1.yaml", ["duration_s=0.15", "bag.split_s=0.05"])
    return bag


def _check_info(info: dict[str, Any], files_exist: Path | None) -> None:
    """The field rules of rosbag2 Jazzy's ``rosbag2_storage/yaml.hpp`` for version 9."""
    assert info["version"] == 9
    assert info["storage_identifier"] in ("mcap", "sqlite3")
    assert isinstance(info["relative_file_paths"], list) and info["relative_file_paths"]
    assert isinstance(info["duration"]["nanoseconds"], int)
    assert isinstance(info["starting_time"]["nanoseconds_since_epoch"], int)
    for f in info["files"]:
        assert set(f) == {"path", "starting_time", "duration", "message_count"}
        if files_exist is not None:
            assert (files_exist / f["path"]).is_file()
    assert [f["path"] for f in info["files"]] == info["relative_file_paths"]
    assert sum(f["message_count"] for f in info["files"]) == info["message_count"]
    assert sum(t["message_count"] for t in info["topics_with_message_count"]) == info["message_count"]
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        assert isinstance(meta["offered_qos_profiles"], list)  # from version 9 a list, never a string
        for q in meta["offered_qos_profiles"]:
            assert set(q) == QOS_KEYS
        assert meta["type_description_hash"] == bags.type_hash(meta["type"])
    assert info["ros_distro"] == "jazzy" and info["custom_data"] is None


def test_top_level_metadata_lists_every_split_by_the_rules_of_rosbag2_jazzy(split_bag: Path) -> None:
    text = (split_bag / "metadata.yaml").read_text(encoding="utf-8")
    assert "custom_data: ~" in text  # as rosbag2 writes it
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    _check_info(info, split_bag)
    # samples at 0 .. 0.15 s in splits of 0.05 s: the last sample opens a fourth
    assert info["relative_file_paths"] == [f"{i:03d}/{i:03d}.mcap" for i in range(4)]
    # counts, start and duration over every split, as the storage holds them
    storage = bags.info(split_bag)
    assert info["message_count"] == storage["messages"]
    assert info["starting_time"]["nanoseconds_since_epoch"] == storage["start_ns"]
    assert info["duration"]["nanoseconds"] == storage["end_ns"] - storage["start_ns"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {t: e["count"] for t, e in storage["topics"].items()}
    # every loop topic's publisher offered its QoS, recorded as such (one profile per publisher)
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in info["topics_with_message_count"]}
    for topic in (*LOOP, "/controller/command"):
        assert len(qos[topic]) == 1 and qos[topic][0]["reliability"] == "reliable"
    assert qos["/supervisor/stop"] == []  # nobody published a stop
    # each split is a bag of its own by the same rules
    for rel in info["relative_file_paths"]:
        split = split_bag / rel.split("/")[0]
        _check_info(yaml.safe_load((split / "metadata.yaml").read_text())["rosbag2_bagfile_information"], split)


@pytest.mark.parametrize("which", ["example1", "pendulum"])
def test_every_message_decodes_with_foxglove_readers_from_the_listing(which: str, split_bag: Path,
                                                                      tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = split_bag if which == "example1" else _run(tmp_path, EXAMPLES / "mujoco_pendulum.yaml",
                                                     ["duration_s=0.05"])[0]
    listing = bags.read_metadata(bag / "metadata.yaml")["relative_file_paths"]
    counts: dict[str, int] = {}
    for rel in listing:
        with (bag / rel).open("rb") as f:
            summary = make_reader(f).get_summary()
            assert summary is not None
            for ch in summary.channels.values():
                schema = summary.schemas[ch.schema_id]
                assert ch.metadata["topic_type_hash"] == bags.type_hash(schema.name)
                assert isinstance(yaml.safe_load(ch.metadata["offered_qos_profiles"]), list)
                if "Header header" in schema.data.decode():
                    # rosbag2's delimiter and the .msg comments
                    assert "\nMSG: std_msgs/msg/Header\n" in schema.data.decode()
                    assert "#" in schema.data.decode()
        with (bag / rel).open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _schema, channel, _message, msg in reader.iter_decoded_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                if channel.topic == "/joint_states":
                    assert list(msg.name) == ["hinge"] and len(msg.position) == 1
    assert counts == {t: e["count"] for t, e in bags.info(bag)["topics"].items() if e["count"]}


def test_the_recorders_fast_mcap_writes_leave_the_bytes_rosbags_own_writer_writes(tmp_path: Path) -> None:
    """Our ``write`` overrides (one pack a record, no search of the connection list, the file written in
    pieces) against rosbags' own."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.storage_mcap import McapWriter

    from sccdc_controller import bagwriter

    class Reference(bagwriter._McapStorage):
        __init__ = McapWriter.__init__  # type: ignore[assignment]
        write = McapWriter.write

    class ReferenceSplit(bagwriter._SplitWriter):
        STORAGE_PLUGINS: ClassVar[dict[Any, Any]] = {StoragePlugin.MCAP: Reference}
        write = Writer.write

    rng = np.random.default_rng(3)
    # enough bytes for several chunks (rosbags closes one past 1 MiB), stamps out of order
    messages = [(int(rng.integers(2)), int(rng.integers(0, 10**12)), rng.bytes(int(rng.integers(4, 2000))))
                for _ in range(3000)]
    files = []
    for name, cls in (("ours", bagwriter._SplitWriter), ("rosbags", ReferenceSplit)):
        writer = cls(tmp_path / name / "bag", version=bagwriter.VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        conns = [writer.add_connection(f"/t{i}", "std_msgs/msg/String", msgdef="string data",
                                       rihs01="RIHS01_" + "0" * 64) for i in range(2)]
        for i, ts, data in messages:
            writer.write(conns[i], ts, data)
        writer.close()
        files.append((tmp_path / name / "bag" / "bag.mcap").read_bytes())  # one name: the listing inside holds it
    assert len(files[0]) > 2 * 2**20 and files[0] == files[1]


def test_the_bag_writer_hands_the_kernel_no_write_larger_than_its_piece_and_loses_no_byte(tmp_path: Path) -> None:
    import io
    import os

    from sccdc_controller import bagwriter

    sizes: list[int] = []

    class Raw(io.FileIO):
        def write(self, b: Any) -> int:
            sizes.append(len(memoryview(b)))
            return super().write(b)

    piece = bagwriter.WRITE_PIECE_BYTES
    parts = [b"\x89MCAP0", os.urandom(3 * piece + 123), memoryview(bytearray(b"xyz")), os.urandom(piece)]
    f = bagwriter._SlicedFile(io.BufferedWriter(Raw(tmp_path / "f", "w")))
    for part in parts:
        assert f.write(part) == len(part)
    assert f.tell() == sum(len(p) for p in parts)
    f.close()
    assert (tmp_path / "f").read_bytes() == b"".join(bytes(p) for p in parts)
    assert max(sizes) <= piece and len(sizes) >= 4  # the 3.x-piece write alone took four


def test_sqlite3_bags_keep_qos_hashes_and_metadata_in_their_tables(tmp_path: Path) -> None:
    bag, _ = _run(tmp_path, EXAMPLES / "example2.yaml", ["duration_s=0.02"], storage="sqlite3")
    info = bags.read_metadata(bag / "metadata.yaml")
    _check_info(info, bag)
    db = bag / info["relative_file_paths"][0]
    con = sqlite3.connect(db)
    try:
        rows = con.execute("SELECT name, type, offered_qos_profiles, type_description_hash FROM topics").fetchall()
        meta = con.execute("SELECT metadata_version, metadata FROM metadata").fetchall()
    finally:
        con.close()
    for name, msgtype, qos, digest in rows:
        assert digest == bags.type_hash(msgtype)
        if name in LOOP:
            assert len(yaml.safe_load(qos)) == 1
    assert meta[0][0] == 9 and "ros_distro: jazzy" in meta[0][1]


def test_two_stacks_in_two_namespaces_share_a_domain_and_record_separately(tmp_path: Path) -> None:
    config = EXAMPLES / "example2.yaml"
    sets = ["duration_s=0.03"]
    results: dict[str, Any] = {}

    def one(ns: str) -> None:
        try:
            results[ns] = _run(tmp_path, config, sets, name=f"bag{ns.replace('/', '_')}", namespace=ns,
                               composed=False)
        except Exception as exc:  # reported below, in the test's thread
            results[ns] = exc

    threads = [threading.Thread(target=one, args=(ns,)) for ns in ("/r1", "/r2")]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=180)
    cfg = cfgmod.load(config, sets)
    offline = simulate(build_loop(cfg))
    for ns in ("/r1", "/r2"):
        assert not isinstance(results[ns], Exception), results[ns]
        bag, info = results[ns]
        topics = bags.info(bag)["topics"]
        assert all(t.startswith(ns + "/") for t in topics), sorted(topics)
        audit = json.loads((bag / "recording.json").read_text())
        assert audit["recorded_equals_published"] and not audit["untrusted_sources"]
        rec = analysis.result_from_bag(build_loop(cfg), bag, 0.0, run=info["run"])
        np.testing.assert_array_equal(rec.x, offline.x)  # and neither saw the other's samples


def test_the_launch_files_run_ends_by_itself_and_its_bag_goes_through_report(tmp_path: Path) -> None:
    """The launch file's nodes and parameters, started as launch_ros starts them (no launch here)."""
    import os

    from sccdc_controller.launching import stack_overrides, stack_processes

    config = EXAMPLES / "example2.yaml"
    bag = tmp_path / "bag"
    short = tmp_path / "example2.yaml"
    short.write_text(config.read_text(encoding="utf-8").replace("duration_s: 10.0", "duration_s: 0.02"))
    common, recorder = stack_overrides(short, "sccdc", bag)
    files = {}
    for label, params in (("common", common), ("recorder", recorder)):
        # launch_ros hands a parameters dict to a node as a params file of its own, after the config
        path = tmp_path / f"launch_params_{label}.yaml"
        path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
        files[label] = path
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs = []
    logs = {}
    # the launch file's processes (launching.stack_processes): in lockstep the recorder in the
    # controller's process, as sccdc run runs it
    layout = stack_processes(short)
    assert [group for group, *_ in layout] == [["recorder", "controller"], ["eso"], ["plant"]]
    for group, pkg, exe, arguments in layout:
        logs[exe] = tmp_path / f"{exe}.log"  # what a node said, for a failure's message
        label = "recorder" if "recorder" in group else "common"
        with logs[exe].open("w") as log:
            procs.append(subprocess.Popen([str(runner.executable(pkg, exe)), *arguments, "--ros-args",
                                           "--params-file", str(short), "--params-file", str(files[label])],
                                          env=env, stdout=log, stderr=subprocess.STDOUT))
    hung: list[str] = []
    try:
        assert procs[0].wait(timeout=120) == 0  # the recorder's process stops by itself: the launch's end
    finally:
        # as launch ends the others: SIGTERM; a node still alive 30 s later is killed, so no
        # test leaves a node behind (one that spun on after SIGTERM skewed every later run)
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                hung.append(Path(str(p.args[0])).name)
                p.kill()
                p.wait()
    # a node's own watch (app.ExitWatch) ends a teardown hung in the middleware within 4 s
    # (seen once in CI, 2026-12-24); what it saved is shown, for the bug report it is
    said = {exe: log.read_text(errors="replace") for exe, log in logs.items()}
    for exe, text in said.items():
        for saved in re.findall(r"teardown error: .* saved to (\S+);", text):
            warnings.warn(f"{exe} hung in its teardown and ended itself: {Path(saved).read_text()[-4000:]}",
                          stacklevel=1)
    assert not hung, f"alive 30 s after SIGTERM, killed: {hung}; " + "; ".join(
        f"{exe}: {said[exe][-1500:]}" for exe in hung)
    run = json.loads((bag / "run.json").read_text())
    assert run["ended"] == "complete" and run["config"] == str(short) and run["steps"] == 200
    out = tmp_path / "report"
    proc = subprocess.run([sys.executable, "-m", "sccdc_controller.cli", "report", str(bag), "--out", str(out)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    cfg = cfgmod.load(short)
    offline = simulate(build_loop(cfg))
    metrics = json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").exists() else None
    assert metrics is None or metrics["tracking_error"]["max_abs"] == offline.document("x", True)[
        "tracking_error"]["max_abs"]


def test_the_launch_file_uses_the_runs_overrides_and_ends_with_the_recorder() -> None:
    from ament_index_python.packages import get_package_share_directory

    text = (Path(get_package_share_directory("sccdc_controller")) / "launch" / "sccdc.launch.py").read_text()
    assert "stack_overrides" in text and "OnProcessExit(target_action=recorder" in text and "Shutdown" in text
    assert "stack_processes(config)" in text  # the processes sccdc run starts, not a list of its own
    share = Path(get_package_share_directory("sccdc_controller")) / "config"
    for name in ("example1.yaml", "example2.yaml", "mujoco_pendulum.yaml", "mujoco_flexjoint.yaml",
                 "models/pendulum.xml", "models/flexjoint.xml", "dds/fastdds_udp_only.xml",
                 "dds/fastdds_realtime.xml"):
        assert (share / name).is_file(), name


def test_the_launch_file_starts_the_processes_sccdc_run_starts(monkeypatch: pytest.MonkeyPatch,
                                                               tmp_path: Path) -> None:
    """The launch file's _stack, run against stand-ins for launch and launch_ros (not on PyPI)."""
    import importlib.util
    import types

    from ament_index_python.packages import get_package_share_directory

    from sccdc_controller.launching import stack_overrides, stack_processes

    class Action:  # every launch class here: what it was made with
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration(Action):
        def perform(self, context: dict[str, str]) -> str:
            return context[self.args[0]]

    stand_ins = {"launch": {"LaunchDescription": Action},
                 "launch.actions": dict.fromkeys(("DeclareLaunchArgument", "EmitEvent", "OpaqueFunction",
                                                  "RegisterEventHandler"), Action),
                 "launch.event_handlers": {"OnProcessExit": Action}, "launch.events": {"Shutdown": Action},
                 "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration},
                 "launch_ros": {}, "launch_ros.actions": {"Node": Action}}
    for name, attrs in stand_ins.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    path = Path(get_package_share_directory("sccdc_controller")) / "launch" / "sccdc.launch.py"
    spec = importlib.util.spec_from_file_location("sccdc_launch_under_test", path)
    assert spec is not None and spec.loader is not None
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    for example in ("example1.yaml", "realtime"):
        config = str(EXAMPLES / "example1.yaml" if example != "realtime" else realtime_example1(tmp_path))
        bag = str(tmp_path / "bag")
        actions = launch_file._stack({"config": config, "controller": "sccdc", "bag": bag})
        nodes, handler = actions[:-1], actions[-1]
        expected = stack_processes(config)
        assert [(n.kwargs["package"], n.kwargs["executable"], tuple(n.kwargs["arguments"])) for n in nodes] == [
            (pkg, exe, args) for _, pkg, exe, args in expected]
        common, recorder_params = stack_overrides(config, "sccdc", bag)
        for node, (group, *_) in zip(nodes, expected, strict=True):
            assert node.kwargs["parameters"] == [config, recorder_params if "recorder" in group else common]
            assert ("name" in node.kwargs) == (len(group) == 1)  # a name would rename every node of a process
        recorder = next(n for n, (group, *_) in zip(nodes, expected, strict=True) if "recorder" in group)
        assert handler.args[0].kwargs["target_action"] is recorder  # the launch ends with the recorder's process
        groups = [group for group, *_ in expected]
        assert groups == ([["recorder", "controller"], ["eso"], ["plant"]] if example != "realtime" else
                          [["recorder"], ["eso"], ["controller"], ["plant"]])


@pytest.mark.parametrize("profile", ["fastdds_udp_only.xml", "fastdds_realtime.xml"])
def test_every_fast_dds_profile_of_the_stack_loads_without_a_parser_error(profile: str) -> None:
    # Fast DDS reports a profile it cannot parse on stderr and goes on with its defaults
    import os

    env = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(ROOT / "config" / "dds" / profile))
    code = "import rclpy; rclpy.init(); n = rclpy.create_node('probe'); n.destroy_node(); rclpy.shutdown()"
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert "XMLPARSER" not in proc.stderr and "Error" not in proc.stderr, proc.stderr


# ------------------------------------------------------------------------------------
# package.xml: every import a dependency rosdep can resolve
# ------------------------------------------------------------------------------------
#: import name -> rosdep key (ROS packages by their own name; pip-only ones from ros2_ws/rosdep.yaml)
_KEYS = {"numpy": "python3-numpy", "yaml": "python3-yaml", "matplotlib": "python3-matplotlib",
         "rosbags": "python3-rosbags-pip", "optuna": "python3-optuna-pip", "mujoco": "python3-mujoco-pip",
         "distributed": "python3-distributed-pip", "dask": "python3-distributed-pip"}
_STDLIB = set(sys.stdlib_module_names)


def _imports(package_dir: Path) -> set[str]:
    import ast

    found: set[str] = set()
    for path in package_dir.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return found


# sccdc_controller's composed executable imports plant_sim, which depends on sccdc_controller:
# declaring it back would be a dependency cycle colcon refuses (README: install both)
@pytest.mark.parametrize(("pkg", "own"), [("sccdc_controller", {"sccdc_controller", "plant_sim"}),
                                          ("plant_sim", {"plant_sim"})])
def test_package_xml_declares_every_import_with_a_key_rosdep_resolves(pkg: str, own: set[str]) -> None:
    src = ROOT / "ros2_ws" / "src" / pkg
    xml = (src / "package.xml").read_text(encoding="utf-8")
    deps = set(re.findall(r"<(?:exec_depend|depend)>([^<]+)</", xml))
    custom = yaml.safe_load((ROOT / "ros2_ws" / "rosdep.yaml").read_text())
    for name in sorted(_imports(src) - _STDLIB - own - {"setuptools", "__future__"}):
        key = _KEYS.get(name, name)
        assert key in deps, f"{pkg}/package.xml: {name} is imported; declare <exec_depend>{key}</exec_depend>"
        if key.endswith("-pip"):
            assert key in custom, f"ros2_ws/rosdep.yaml has no rule for {key}"
    if pkg == "sccdc_controller":
        assert {"launch", "launch_ros"} <= deps  # the launch file's
