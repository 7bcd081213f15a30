"""The names of the variables in the expression graph and in generated code, minted here only.

Every variable of a derived law is one of: the time ``t``, a state ``x_i``, an observer
state (``xh_i``, ``xe_i``), a plant constant (``c_<name>``), or a parameter that comes from
the configuration (a gain ``k_i``, ``b_i``, ``L_i``, an observer gain ``w_i``, ``l_j``,
``lp_j``). :func:`source` maps each parameter back to its config key and index, so a
derivation carries the map from its variables to the values a config gives them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

TIME = "t"
INPUT = "u"


def state(i: int) -> str:
    """``x_i`` (1-based)."""
    return f"x{i}"


def next_state(i: int) -> str:
    """``x_i`` at the next sample (the observer's first-order-hold step)."""
    return f"x{i}_next"


def estimate(i: int) -> str:
    """``xh_i``: the observer's estimate of ``x_i``."""
    return f"xh{i}"


def disturbance(i: int) -> str:
    """``xe_i``: the observer's estimate of ``Delta_i``."""
    return f"xe{i}"


def eso_prior(k: int) -> str:
    """``p_k``: row ``k`` (0-based) of the observer's next state known before the input and the sample."""
    return f"qp{k}"


def eso_prior_du(k: int) -> str:
    """``b_k``: the input's coefficient in row ``k`` (0-based) of the observer's next state."""
    return f"qb{k}"


def estimated_state(name: str) -> int | None:
    """``i`` for ``xh_i``, else None."""
    return int(name[2:]) if name.startswith("xh") and name[2:].isdigit() else None


def estimated_disturbance(name: str) -> int | None:
    """``i`` for ``xe_i``, else None."""
    return int(name[2:]) if name.startswith("xe") and name[2:].isdigit() else None


def constant(name: str) -> str:
    """A plant constant; the prefix keeps it apart from gains."""
    return f"c_{name}"


def constant_name(var: str) -> str:
    """The plant constant a ``c_<name>`` variable stands for."""
    assert var.startswith("c_")
    return var[2:]


def omega(i: int) -> str:
    return f"w{i}"


def eso_l(j: int) -> str:
    """``l_j`` of the polynomial ``s^2 + l1 s + l2`` (eso2)."""
    return f"l{j}"


def eso_lp(j: int) -> str:
    """``l_j`` of the polynomial ``s^3 + l1 s^2 + l2 s + l3`` (eso3)."""
    return f"lp{j}"


def gain(kind: str, i: int) -> str:
    """``k_i``, ``b_i`` or ``L_i``."""
    assert kind in ("k", "b", "L")
    return f"{kind}{i}"


@dataclass(frozen=True)
class Source:
    """Where the value of a generated-code parameter comes from: ``params[key][index]``."""

    var: str
    key: str
    index: int | None

    def value(self, params: Mapping[str, Any]) -> float:
        raw = params[self.key]
        return float(raw if self.index is None else raw[self.index])


def source(var: str, law: str) -> Source:
    """The config key (and index) of a parameter variable of the derived ``law``."""
    if var.startswith("c_"):
        return Source(var, f"plant.constants.{var[2:]}", None)
    if var.startswith("lp"):
        return Source(var, "eso.l_position", int(var[2:]) - 1)
    if var[0] == "l" and var[1:].isdigit():
        return Source(var, "eso.l", int(var[1:]) - 1)
    if var[0] == "w" and var[1:].isdigit():
        return Source(var, "eso.omega", int(var[1:]) - 1)
    if var[0] in "kbL" and var[1:].isdigit():
        key = {"k": f"{law}.k", "b": "sccdc.b", "L": "sccdc.L"}[var[0]]
        return Source(var, key, int(var[1:]) - 1)
    raise ValueError(f"{var!r} is not a parameter variable")
