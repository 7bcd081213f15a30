"""Test fixtures: a ROS domain and a derivation cache per test; the checkout's paths."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

ROOT = Path(__file__).resolve().parents[1]
# CI (.ci/run sets CI) draws the same examples for each property test every time, so a clean
# clone lands or fails on its code, not on its draw; other runs keep exploring, and a case
# they find goes into its test as an @example (test_hostile.py has one)
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
# Domain ids stay in 1..101: above 101, Fast DDS's ports (7400 + 250 * id + ...) fall into
# Linux's ephemeral range (32768-60999), where any outgoing socket can take a port a
# participant needs; three-process runs were seen to stall at start-up on such domains.
_DOMAIN_OFFSET = (os.getpid() * 37) % 101


def _domain(k: int) -> int:
    return 1 + (_DOMAIN_OFFSET + k) % 101


# ROS tests get their own domain and stay on this host, so parallel runs do not cross-talk
os.environ["ROS_DOMAIN_ID"] = str(_domain(0))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_SECURITY_ENABLE", None)
os.environ.pop("SCCDC_DOMAIN_PER_RUN", None)
# the package under test: the working tree's, or a copy ($SCCDC_SOURCE, tools/mutations.py)
sys.path.insert(0, os.environ.get("SCCDC_SOURCE", str(ROOT / "ros2_ws" / "src" / "sccdc_controller")))

_domains = iter(range(1, 10**6))


@pytest.fixture(autouse=True)
def _own_ros_domain(monkeypatch: pytest.MonkeyPatch) -> None:
    # a domain per test: a stopped stack's publishers stay in the DDS graph until their
    # lease expires, and the controller counts them as extra (forged) sources
    monkeypatch.setenv("ROS_DOMAIN_ID", str(_domain(next(_domains))))


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SCCDC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "derivations"))


EXAMPLES = ROOT / "config"
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def figure(request: pytest.FixtureRequest) -> Any:
    """``figure(key, value, text)``: a figure of this test, printed and, under
    ``$SCCDC_FIGURES``, appended to that JSON-lines file for docs/reliability.md."""
    import json

    def record(key: str, value: Any, text: str = "") -> None:
        print(text or f"{key}: {value}")
        path = os.environ.get("SCCDC_FIGURES")
        if path:
            with open(path, "a", encoding="utf-8") as f:
                f.write(json.dumps({"test": request.node.nodeid, "key": key, "value": value,
                                    "text": text or f"{key}: {value}"}) + "\n")

    return record


def realtime_example1(folder: Path) -> Path:
    """Example 1's params file with ``timing.mode: realtime``, written into ``folder``."""
    import yaml

    doc = yaml.safe_load((EXAMPLES / "example1.yaml").read_text())
    doc["/**"]["ros__parameters"]["timing"] = {"mode": "realtime"}
    path = folder / "example1_realtime.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def spin_until(executor: Any, done: Any, timeout_s: float = 10.0) -> None:
    """Spin ``executor`` until ``done()`` (fails the test after ``timeout_s``)."""
    import time

    end = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < end, "timed out waiting for the node"
        executor.spin_once(timeout_sec=0.01)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    # the tests that SIGKILL a node on purpose leave its shared-memory files in /dev/shm
    from sccdc_controller import shm

    print(f"\n{shm.clean_zombies()}")
