"""Configurations built in code, shared by the tests and the benchmarks.

:func:`chain_params` is an n-th order chain ``x_i' = x_{i+1} + 0.1 sin(x_i) + 0.5 sin(t)``
with SCCDC gains, the plant the suite uses wherever the order matters.
"""

from __future__ import annotations

from typing import Any

from .core import config as cfgmod


def chain_params(n: int, **over: Any) -> dict[str, Any]:
    """The raw parameters of the n-th order chain; ``over`` replaces any of them.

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
    return cfgmod.make(params, "<code>")


def params_yaml(params: dict[str, Any], header: str = "") -> str:
    """``params`` (dotted names) as a ROS 2 params file, the layout every tool reads."""
    tree: dict[str, Any] = {}
    for name, value in params.items():
        node = tree
        *parents, leaf = name.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    body = cfgmod.dump_yaml({"/**": {"ros__parameters": tree}})
    return "".join(f"# {line}\n" for line in header.splitlines()) + body
