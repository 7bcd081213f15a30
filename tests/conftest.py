"""Shared helpers: configs built in code, so tests state their plant in one place."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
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
sys.path.insert(0, str(ROOT / "ros2_ws" / "src" / "sccdc_controller"))

from sccdc_controller.core import config as cfgmod  # noqa: E402

_domains = iter(range(1, 10**6))


@pytest.fixture(autouse=True)
def _own_ros_domain(monkeypatch: pytest.MonkeyPatch) -> None:
    # a domain per test: a stopped stack's publishers stay in the DDS graph until their
    # lease expires, and the controller counts them as extra (forged) sources
    monkeypatch.setenv("ROS_DOMAIN_ID", str(_domain(next(_domains))))


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SCCDC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "derivations"))


def chain_params(n: int, **over: Any) -> dict[str, Any]:
    """An n-th order chain ``x_i' = x_{i+1} + 0.1 sin(x_i) + 0.5 sin(t)`` with SCCDC gains.

    ``b_i`` grows with ``L_i^2`` so that the coupling term ``b_{i-1} D_i / (b_i D_{i-1})`` of
    eq. (14) stays of order one for every n.
    """
    barriers = [0.8] + [3.0 * 2**i for i in range(n - 1)]
    p: dict[str, Any] = {
        "dt_s": 1e-3,
        "duration_s": 4.0,
        "plant.order": n,
        "plant.mu": ["1"] * (n - 1) + ["1 + 0.2*cos(x1)"],
        "plant.G": [f"0.1*sin(x{i})" for i in range(1, n + 1)],
        "plant.delta": ["0.5*sin(t)"] * n,
        "plant.x0": [0.1] * n,
        "plant.k_c": [1.0] + [50.0] * (n - 1),
        "plant.substeps": 2,
        "reference.x1d": "0.2*sin(t)",
        "eso.kind": ["eso2"] * n,
        "eso.omega": [10.0] * n,
        "sccdc.k": [3.0] * n,
        "sccdc.b": [1e-5 * (L / 0.8) ** 2 for L in barriers],
        "sccdc.L": barriers,
        "fnrcdc.k": [4.0] * n,
        "flc.k": [4.0] * n,
        "rfc.k": [4.0] * n,
    }
    p.update(over)
    return p


def make_config(params: dict[str, Any]) -> cfgmod.Config:
    return cfgmod.Config(cfgmod.validate(params, "<test>"), "<test>")


EXAMPLES = ROOT / "config"
os.environ.setdefault("MPLBACKEND", "Agg")
