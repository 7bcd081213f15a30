"""Two hosts: the plant in one network namespace, ESO and controller in another.

The test builds its own network: two namespaces joined by a veth pair (10.231.k.1/24 and
.2/24), loopback up, a multicast route on the veth so that the default SUBNET discovery of
Fast DDS works, and ``ROS_STATIC_PEERS`` naming the other side as well. Each process is
started with ``ip netns exec`` (which execs, so the PID stays the node's). Then:

1. lockstep across the hosts must give the trajectory of the offline simulator, bit for bit,
   as it does on one host;
2. in real time, the link is cut (``ip link set ... down``) for a second: the controller's
   watchdog must go to safe mode, and come back once the link is restored.

Needs root and iproute2 (as on this project's machine); skipped with the reason otherwise.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import EXAMPLES

pytest.importorskip("rclpy", reason="ROS 2 wheels not importable (run through bin/test)")

from sccdc_controller import analysis, runner
from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.simulate import build_loop, simulate

pytestmark = pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None,
                                reason="needs root and iproute2 to create network namespaces")


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


@dataclass
class Hosts:
    ns: tuple[str, str]
    addr: tuple[str, str]
    link: str  # the veth end in namespace 0

    def env(self, side: int) -> dict[str, str]:
        # UDP only, as between two machines (bin/env.sh names this profile only for SUBNET, and the
        # suite runs under LOCALHOST): shared memory would join the two namespaces through /dev/shm
        env = dict(os.environ, PYTHONUNBUFFERED="1", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
                   ROS_STATIC_PEERS=self.addr[1 - side],
                   FASTRTPS_DEFAULT_PROFILES_FILE=str(Path(__file__).resolve().parents[1] / "config" / "dds"
                                                      / "fastdds_udp_only.xml"))
        return env

    def argv(self, side: int, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.ns[side], *argv]


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    k = os.getpid() % 250
    ns = (f"sccdc_a{os.getpid()}", f"sccdc_b{os.getpid()}")
    veth = (f"sva{os.getpid()}"[:15], f"svb{os.getpid()}"[:15])
    addr = (f"10.231.{k}.1", f"10.231.{k}.2")
    try:
        for name in ns:
            _ip("netns", "add", name)
            _ip("-n", name, "link", "set", "lo", "up")
        _ip("link", "add", veth[0], "netns", ns[0], "type", "veth", "peer", "name", veth[1], "netns", ns[1])
        for side in (0, 1):
            _ip("-n", ns[side], "addr", "add", f"{addr[side]}/24", "dev", veth[side])
            _ip("-n", ns[side], "link", "set", veth[side], "up", "multicast", "on")
            _ip("-n", ns[side], "route", "add", "224.0.0.0/4", "dev", veth[side])
        yield Hosts(ns, addr, veth[0])
    finally:
        for name in ns:
            subprocess.run(["ip", "netns", "del", name], check=False, capture_output=True)


def _start(h: Hosts, loop: runner.ProcessGroup, sets: list[str], extra: dict[str, str], recorder: str = "") -> None:
    config = str(EXAMPLES / "example2.yaml")
    if recorder:
        rec = {**extra, "bag.path": recorder}
        loop.start("recorder", h.argv(1, [str(runner.executable(*runner.EXECUTABLES["recorder"])),
                                           *runner.ros_args(config, sets, rec)]), h.env(1))
    for name in ("eso", "controller"):
        loop.start(name, h.argv(1, [str(runner.executable(*runner.EXECUTABLES[name])),
                                     *runner.ros_args(config, sets, extra)]), h.env(1))
    loop.start("plant", h.argv(0, [str(runner.executable(*runner.EXECUTABLES["plant"])),
                                    *runner.ros_args(config, sets, extra)]), h.env(0))


def test_lockstep_across_two_hosts_reproduces_the_offline_simulation(hosts: Hosts, tmp_path: Path,
                                                                  figure: Any) -> None:
    duration, dt = 0.05, 1e-4
    steps = round(duration / dt)
    sets = [f"duration_s={duration}"]
    bag = tmp_path / "bag"
    extra = {"lockstep.recorder": "true", "bag.expect_samples": str(steps + 1)}
    loop = runner.ProcessGroup(quiet=True)
    start = time.monotonic()
    try:
        _start(hosts, loop, sets, extra, recorder=str(bag))
        recorder = loop.procs[0]
        while recorder.popen.poll() is None:
            assert time.monotonic() - start < 120, f"no end across the hosts:\n{loop.tails()}"
            time.sleep(0.1)
    finally:
        loop.stop()
    wall = time.monotonic() - start
    cfg = cfgmod.load(EXAMPLES / "example2.yaml", sets)
    rec = analysis.result_from_bag(build_loop(cfg), bag, 0.0)
    offline = simulate(build_loop(cfg), duration_s=duration)
    diff = float(np.max(np.abs(rec.x - offline.x[: len(rec.x)])))
    assert len(rec.x) == steps + 1
    assert diff <= 1e-9
    figure("two_hosts_lockstep", diff,
           f"two hosts, lockstep: {steps} periods across {hosts.addr[0]} <-> {hosts.addr[1]} in {wall:.1f} s "
           f"(start-up included), max |x_ros - x_offline| = {diff:.3g}")


def _log_time(loop: runner.ProcessGroup, pattern: str, after: float) -> float | None:
    """Wall time (from the ROS log stamp) of the first line matching ``pattern`` after ``after``."""
    for line in list(loop.log):
        m = re.match(r"\[controller\] \[\w+\] \[(\d+\.\d+)\] \[controller\]: (.*)$", line)
        if m and float(m.group(1)) > after and re.search(pattern, m.group(2)):
            return float(m.group(1))
    return None


def test_cut_link_between_hosts_puts_the_controller_in_safe_mode_and_it_recovers(hosts: Hosts, figure: Any) -> None:
    dt = 5e-3
    sets = ["timing.mode=realtime", f"dt_s={dt}", "duration_s=600.0", "watchdog.deadline_periods=5.0",
            "watchdog.max_age_periods=3.0", "plant.x0=[0.0,1.5708,0.0]"]
    loop = runner.ProcessGroup(quiet=True)
    try:
        _start(hosts, loop, sets, {"lockstep.recorder": "false"})
        deadline = time.monotonic() + 60
        while _log_time(loop, "every publisher matched", 0.0) is None:
            assert time.monotonic() < deadline, f"the loop never closed across the hosts:\n{loop.tails()}"
            time.sleep(0.1)
        time.sleep(1.0)
        cut = time.time()
        _ip("-n", hosts.ns[0], "link", "set", hosts.link, "down")
        time.sleep(1.0)
        _ip("-n", hosts.ns[0], "link", "set", hosts.link, "up")
        restored = time.time()
        end = time.monotonic() + 10
        while _log_time(loop, "the law acts again", restored) is None and time.monotonic() < end:
            time.sleep(0.1)
    finally:
        loop.stop()
    tripped = _log_time(loop, "safe mode", cut)
    assert tripped is not None, f"no safe mode after the link was cut:\n{loop.tails()}"
    back = _log_time(loop, "the law acts again", restored)
    ctl = "\n".join(line for line in loop.log if line.startswith("[controller] ["))
    assert back is not None, f"no recovery after the link came back:\n{ctl[-3000:]}"
    reason = next(line for line in loop.log if "safe mode (" in line and "[controller]" in line).split("): ", 1)[-1]
    figure("two_hosts_cut", 1e3 * (tripped - cut),
           f"two hosts, link cut for 1 s: safe mode {1e3 * (tripped - cut):.0f} ms after the cut ({reason}); "
           f"the law acts again {1e3 * (back - restored):.0f} ms after the link came back")
