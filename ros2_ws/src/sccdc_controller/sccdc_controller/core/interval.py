"""Interval enclosures of expression-graph nodes over a box of variable ranges.

Used where a check must hold over a whole set, not at sampled points: the input gains
``mu_i`` over the constraint box (eq. (1) needs ``|mu_i|`` bounded away from 0 there) and
the reference over all time (Assumption 2). The enclosures are conservative (every value
the expression takes on the box lies inside), not tight: an inconclusive enclosure sends
the caller to a dense grid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from .expr import Graph

Interval = tuple[float, float]
_WHOLE: Interval = (-math.inf, math.inf)


def _mul(a: Interval, b: Interval) -> Interval:
    products = []
    for p in a:
        for q in b:
            if (p == 0.0 and math.isinf(q)) or (q == 0.0 and math.isinf(p)):
                products.append(0.0)
            else:
                products.append(p * q)
    return (min(products), max(products))


def _div(a: Interval, b: Interval) -> Interval:
    lo, hi = b
    if lo <= 0.0 <= hi:
        return _WHOLE
    return _mul(a, (1.0 / hi, 1.0 / lo))


def _periodic(a: Interval, f: str) -> Interval:
    lo, hi = a
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi - lo >= 2.0 * math.pi:
        return (-1.0, 1.0)
    fn = math.sin if f == "sin" else math.cos
    vals = [fn(lo), fn(hi)]
    # extrema where the argument crosses pi/2 + k pi (sin) or k pi (cos)
    shift = math.pi / 2.0 if f == "sin" else 0.0
    k = math.ceil((lo - shift) / math.pi)
    while shift + k * math.pi <= hi:
        vals.append(fn(shift + k * math.pi))
        k += 1
    return (min(vals), max(vals))


def _powc(a: Interval, p: float) -> Interval:
    lo, hi = a
    if p.is_integer():
        ip = int(p)
        if ip >= 0:
            if ip % 2 == 0:
                low = 0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi)) ** ip
                return (low, max(abs(lo), abs(hi)) ** ip)
            return (lo**ip, hi**ip)
        return _div((1.0, 1.0), _powc(a, -p))
    if lo < 0.0:
        return _WHOLE  # undefined for negative bases; the caller's grid decides
    if p > 0:
        return (lo**p, hi**p)
    return (hi**p, math.inf if lo == 0.0 else lo**p)


def _monotone(a: Interval, f: str) -> Interval:
    lo, hi = a
    if f == "exp":
        return (math.exp(min(lo, 700.0)), math.inf if hi > 700.0 else math.exp(hi))
    if f == "log":
        if lo <= 0.0:
            return _WHOLE
        return (math.log(lo), math.log(hi) if math.isfinite(hi) else math.inf)
    if f == "sqrt":
        if lo < 0.0:
            return _WHOLE
        return (math.sqrt(lo), math.sqrt(hi))
    if f == "tanh":
        return (math.tanh(lo), math.tanh(hi))
    if f == "atan":
        return (math.atan(lo), math.atan(hi))
    raise AssertionError(f)


def enclose(graph: Graph, root: int, box: Mapping[str, Interval]) -> Interval:
    """An interval holding every value of ``root`` with its variables in ``box``.

    A variable not in ``box`` is unbounded.
    """
    val: dict[int, Interval] = {}
    for nid in graph._topo([root]):
        nd = graph.nodes[nid]
        a = [val[i] for i in nd.args]
        op = nd.op
        if op == "const":
            r: Interval = (nd.value, nd.value)
        elif op == "var":
            r = box.get(nd.name, _WHOLE)
        elif op == "add":
            r = (a[0][0] + a[1][0], a[0][1] + a[1][1])
        elif op == "mul":
            r = _mul(a[0], a[1])
        elif op == "div":
            r = _div(a[0], a[1])
        elif op == "powc":
            r = _powc(a[0], nd.value)
        elif op in ("sin", "cos"):
            r = _periodic(a[0], op)
        elif op in ("exp", "log", "sqrt", "tanh", "atan"):
            r = _monotone(a[0], op)
        elif op == "abs":
            lo, hi = a[0]
            r = (0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi)), max(abs(lo), abs(hi)))
        elif op == "sign":
            lo, hi = a[0]
            r = (-1.0 if lo < 0 else (0.0 if lo == 0 else 1.0), 1.0 if hi > 0 else (0.0 if hi == 0 else -1.0))
        else:  # tan and anything unbounded
            r = _WHOLE
        if math.isnan(r[0]) or math.isnan(r[1]):
            r = _WHOLE
        val[nid] = r
    return val[root]
