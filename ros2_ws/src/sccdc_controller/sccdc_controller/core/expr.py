"""Safe expressions, an expression DAG with exact derivatives, and code generation.

Config files define plant functions (``mu_i``, ``G_i``, ``Delta_i``) and the reference
``x1d(t)`` as text. That text is **never executed**: :func:`parse` walks Python's
``ast`` of it and accepts only numbers, whitelisted names and whitelisted functions,
building nodes of a :class:`Graph`.

The graph is hash-consed (every distinct ``(op, operands)`` exists once), so the
repeated differentiation that backstepping needs (``alpha_i`` contains the partial
derivatives of ``alpha_{i-1}``, which contain those of ``alpha_{i-2}`` ...) shares
sub-expressions instead of copying trees. That is what keeps derivation and per-step
cost polynomial in the order ``n`` where naive symbolic differentiation swells.

:func:`compile_function` turns a set of output nodes into straight-line Python over
floats (one local per node, ``math`` functions), which is the cheapest form plain
CPython evaluates.
"""

from __future__ import annotations

import ast
import keyword
import math
import re
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .errors import BarrierCrossedError, ConfigError

#: functions allowed in config expressions, with their arity
FUNCTIONS: dict[str, int] = {
    "sin": 1,
    "cos": 1,
    "tan": 1,
    "exp": 1,
    "log": 1,
    "sqrt": 1,
    "tanh": 1,
    "atan": 1,
    "abs": 1,
    "sign": 1,
}

#: named mathematical constants allowed in config expressions
MATH_CONSTANTS: dict[str, float] = {"pi": math.pi, "e": math.e}

_UNARY_OPS = frozenset(FUNCTIONS)
_BINARY = frozenset({"add", "mul", "div"})


def _sign(v: float) -> float:
    return (v > 0.0) - (v < 0.0)


@dataclass(frozen=True)
class Node:
    """One node of a :class:`Graph`: ``op`` with operand node ids ``args`` or a payload."""

    op: str
    args: tuple[int, ...] = ()
    value: float = 0.0
    name: str = ""


class Graph:
    """A hash-consed expression DAG with constant folding and exact differentiation.

    Node ids are ints; operations return ids. ``powc`` is a power with a constant real
    exponent (stored in ``value``).
    """

    def __init__(self) -> None:
        self.nodes: list[Node] = []
        self._index: dict[Node, int] = {}
        self._diff_memo: dict[tuple[int, int], int] = {}
        self.zero = self.const(0.0)
        self.one = self.const(1.0)

    # -- construction ---------------------------------------------------------------
    def _intern(self, node: Node) -> int:
        found = self._index.get(node)
        if found is not None:
            return found
        self.nodes.append(node)
        nid = len(self.nodes) - 1
        self._index[node] = nid
        return nid

    def const(self, value: float) -> int:
        """Return the node of a numeric constant."""
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"non-finite constant {value!r} in an expression")
        return self._intern(Node("const", value=v + 0.0))

    def var(self, name: str) -> int:
        """Return the node of a free variable (a state, ``t`` or a parameter)."""
        if not name.isidentifier() or keyword.iskeyword(name):
            raise ValueError(f"variable name {name!r:.80} is not an identifier")
        return self._intern(Node("var", name=name))

    def is_const(self, a: int) -> bool:
        return self.nodes[a].op == "const"

    def value(self, a: int) -> float:
        return self.nodes[a].value

    def add(self, a: int, b: int) -> int:
        if self.is_const(a) and self.is_const(b):
            return self.const(self.value(a) + self.value(b))
        if a == self.zero:
            return b
        if b == self.zero:
            return a
        if a > b:  # commutative: one canonical operand order shares more nodes
            a, b = b, a
        return self._intern(Node("add", (a, b)))

    def mul(self, a: int, b: int) -> int:
        if self.is_const(a) and self.is_const(b):
            return self.const(self.value(a) * self.value(b))
        if self.zero in (a, b):
            return self.zero
        if a == self.one:
            return b
        if b == self.one:
            return a
        if a > b:
            a, b = b, a
        return self._intern(Node("mul", (a, b)))

    def neg(self, a: int) -> int:
        return self.mul(self.const(-1.0), a)

    def sub(self, a: int, b: int) -> int:
        if a == b:
            return self.zero
        return self.add(a, self.neg(b))

    def div(self, a: int, b: int) -> int:
        if b == self.one:
            return a
        if a == self.zero:
            return self.zero
        if self.is_const(b):
            if self.value(b) == 0.0:
                raise ConfigError("division by the constant zero in an expression")
            return self.mul(self.const(1.0 / self.value(b)), a)
        return self._intern(Node("div", (a, b)))

    def powc(self, a: int, p: float) -> int:
        """``a ** p`` for a constant real exponent ``p``."""
        if p == 0.0:
            return self.one
        if p == 1.0:
            return a
        if not math.isfinite(p):
            raise ConfigError(f"exponent {p!r} is not finite")
        if self.is_const(a):
            base = self.value(a)
            try:
                value = base**p
            except (OverflowError, ZeroDivisionError, ValueError):
                raise ConfigError(f"constant {base!r} ** {p!r} is undefined") from None
            if isinstance(value, complex):
                raise ConfigError(f"constant {base!r} ** {p!r} is not real (a negative base with a "
                                  "non-integer exponent)")
            return self.const(value)
        return self._intern(Node("powc", (a,), value=float(p)))

    def func(self, name: str, a: int) -> int:
        if name not in _UNARY_OPS:
            raise ConfigError(f"unknown function {name!r}")
        if self.is_const(a):
            v = self.value(a)
            try:
                return self.const(_MATH_FUNCS[name](v))
            except (ValueError, OverflowError):
                raise ConfigError(f"{name}({v!r}) is undefined or overflows (constant folding)") from None
        return self._intern(Node(name, (a,)))

    def sum(self, terms: Iterable[int]) -> int:
        acc = self.zero
        for term in terms:
            acc = self.add(acc, term)
        return acc

    # -- structure ------------------------------------------------------------------
    def free_vars(self, roots: Iterable[int]) -> set[str]:
        """Names of the variables the given nodes depend on."""
        seen: set[int] = set()
        names: set[str] = set()
        stack = list(roots)
        while stack:
            nid = stack.pop()
            if nid in seen:
                continue
            seen.add(nid)
            node = self.nodes[nid]
            if node.op == "var":
                names.add(node.name)
            stack.extend(node.args)
        return names

    def count(self, roots: Iterable[int]) -> int:
        """Number of non-leaf nodes reachable from ``roots`` (evaluation cost)."""
        return len([n for n in self._topo(list(roots)) if self.nodes[n].op not in ("var", "const")])

    def _topo(self, roots: Sequence[int]) -> list[int]:
        order: list[int] = []
        seen: set[int] = set()
        for root in roots:
            if root in seen:
                continue
            stack: list[tuple[int, bool]] = [(root, False)]
            while stack:
                nid, expanded = stack.pop()
                if expanded:
                    order.append(nid)
                    continue
                if nid in seen:
                    continue
                seen.add(nid)
                stack.append((nid, True))
                for arg in reversed(self.nodes[nid].args):
                    if arg not in seen:
                        stack.append((arg, False))
        return order

    # -- exact differentiation ------------------------------------------------------
    def diff(self, a: int, wrt: int) -> int:
        """Exact partial derivative of node ``a`` with respect to variable node ``wrt``.

        Forward-mode source transformation over the DAG with a memo per
        ``(node, variable)``, so shared sub-expressions are differentiated once.
        """
        if self.nodes[wrt].op != "var":
            raise ValueError("can only differentiate with respect to a variable")
        memo = self._diff_memo
        for nid in self._topo([a]):
            key = (nid, wrt)
            if key in memo:
                continue
            memo[key] = self._diff_node(nid, wrt)
        return memo[(a, wrt)]

    def _diff_node(self, nid: int, wrt: int) -> int:
        node = self.nodes[nid]
        memo = self._diff_memo
        op = node.op
        if op == "const":
            return self.zero
        if op == "var":
            return self.one if nid == wrt else self.zero
        d = [memo[(arg, wrt)] for arg in node.args]
        if all(di == self.zero for di in d):
            return self.zero
        if op == "add":
            return self.add(d[0], d[1])
        if op == "mul":
            a, b = node.args
            return self.add(self.mul(d[0], b), self.mul(a, d[1]))
        if op == "div":
            a, b = node.args
            # d(a/b) = (da - (a/b) db) / b reuses the quotient node itself
            return self.div(self.sub(d[0], self.mul(nid, d[1])), b)
        (a,) = node.args
        da = d[0]
        if op == "powc":
            p = node.value
            return self.mul(self.mul(self.const(p), self.powc(a, p - 1.0)), da)
        if op == "sin":
            return self.mul(self.func("cos", a), da)
        if op == "cos":
            return self.mul(self.neg(self.func("sin", a)), da)
        if op == "tan":
            return self.mul(self.add(self.one, self.powc(nid, 2.0)), da)
        if op == "exp":
            return self.mul(nid, da)
        if op == "log":
            return self.div(da, a)
        if op == "sqrt":
            return self.div(da, self.mul(self.const(2.0), nid))
        if op == "tanh":
            return self.mul(self.sub(self.one, self.powc(nid, 2.0)), da)
        if op == "atan":
            return self.div(da, self.add(self.one, self.powc(a, 2.0)))
        if op == "abs":
            return self.mul(self.func("sign", a), da)
        if op == "sign":
            return self.zero
        raise AssertionError(f"no derivative rule for {op}")

    def substitute(self, root: int, mapping: dict[str, int]) -> int:
        """``root`` with the variables named in ``mapping`` replaced by the given nodes."""
        done: dict[int, int] = {}
        for nid in self._topo([root]):
            node = self.nodes[nid]
            if node.op == "var":
                done[nid] = mapping.get(node.name, nid)
            elif node.op == "const":
                done[nid] = nid
            else:
                args = [done[a] for a in node.args]
                if node.op == "add":
                    done[nid] = self.add(*args)
                elif node.op == "mul":
                    done[nid] = self.mul(*args)
                elif node.op == "div":
                    done[nid] = self.div(*args)
                elif node.op == "powc":
                    done[nid] = self.powc(args[0], node.value)
                else:
                    done[nid] = self.func(node.op, args[0])
        return done[root]

    # -- serialisation (the derivation cache stores graphs, never code) --------------
    def to_json(self) -> list[list[Any]]:
        return [[n.op, list(n.args), n.value, n.name] for n in self.nodes]

    @classmethod
    def from_json(cls, rows: Sequence[Sequence[Any]]) -> Graph:
        g = cls()
        g.nodes.clear()
        g._index.clear()
        allowed = _UNARY_OPS | _BINARY | {"const", "var", "powc"}
        for i, row in enumerate(rows):
            op, args, value, name = row
            if op not in allowed or any(not (0 <= a < i) for a in args):
                raise ValueError(f"corrupt graph cache at node {i}")
            if op == "var" and not str(name).isidentifier():
                raise ValueError(f"corrupt graph cache at node {i}")
            node = Node(str(op), tuple(int(a) for a in args), float(value), str(name))
            g.nodes.append(node)
            g._index[node] = i
        g.zero = g.const(0.0)
        g.one = g.const(1.0)
        return g


_MATH_FUNCS: dict[str, Callable[[float], float]] = {
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "exp": math.exp,
    "log": math.log,
    "sqrt": math.sqrt,
    "tanh": math.tanh,
    "atan": math.atan,
    "abs": abs,
    "sign": _sign,
}


# ------------------------------------------------------------------------------------
# Safe parsing
# ------------------------------------------------------------------------------------
#: deepest nesting of an expression (sums and products of many terms do not count: their
#: chains are folded iteratively)
MAX_DEPTH = 100
MAX_LENGTH = 10_000
# how a number is written in an expression: decimal only. Python's parser also reads 0x1, 0o7,
# 0b1 and 1_000 as numbers, and "0x1" is one keystroke from 0*x1
_DECIMAL = re.compile(r"(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def parse(text: str, graph: Graph, names: Mapping[str, int], where: str) -> int:
    """Parse config expression ``text`` into ``graph`` without executing anything.

    Parameters
    ----------
    text
        The expression, in Python syntax restricted to numbers, ``+ - * / **``,
        parentheses, the names in ``names`` and :data:`MATH_CONSTANTS`, and calls of
        :data:`FUNCTIONS`.
    graph
        Graph to build the expression in.
    names
        Allowed variable names mapped to their nodes.
    where
        The config parameter the text came from, for error messages.

    Raises
    ------
    ConfigError
        On any syntax or construct outside the whitelist, a literal beyond the floats, a
        constant sub-expression that is undefined (``log(0)``), or nesting deeper than
        :data:`MAX_DEPTH`, naming ``where``.
    """
    if not isinstance(text, str):
        raise ConfigError(f"{where}: expected an expression string, got {text!r:.100}")
    if len(text) > MAX_LENGTH:
        raise ConfigError(f"{where}: expression longer than {MAX_LENGTH} characters")
    source = text.strip()
    try:
        with warnings.catch_warnings():
            # the parser warns of some texts ("1if x"), on stderr, where the user reads it as
            # noise; as an error it is a SyntaxError, and a ConfigError naming the parameter
            warnings.simplefilter("error", SyntaxWarning)
            tree = ast.parse(source, mode="eval")
    except SyntaxError as exc:
        raise ConfigError(f"{where}: cannot parse {text[:200]!r}: {exc.msg}") from None
    except (RecursionError, MemoryError, ValueError) as exc:
        # the C parser's own limits (nesting, huge literals) surface as these
        raise ConfigError(f"{where}: Python's parser gives up on this expression ({type(exc).__name__}: "
                          f"{str(exc)[:200]}): too deeply nested, or a chain of about 1000 or more operators; "
                          "factor it, or name parts of it as plant constants") from None

    def fail(why: str) -> ConfigError:
        return ConfigError(
            f"{where}: {why} in {text[:200]!r}; allowed are numbers, + - * / **, the names "
            f"{sorted(names) + sorted(MATH_CONSTANTS)} and the functions {sorted(FUNCTIONS)}"
        )

    def binary(op: ast.operator, left: int, right: int) -> int:
        if isinstance(op, ast.Add):
            return graph.add(left, right)
        if isinstance(op, ast.Sub):
            return graph.sub(left, right)
        if isinstance(op, ast.Mult):
            return graph.mul(left, right)
        if isinstance(op, ast.Div):
            return graph.div(left, right)
        if isinstance(op, ast.Pow):
            if graph.is_const(right):
                return graph.powc(left, graph.value(right))
            # a ** b with a non-constant exponent is exp(b log a), defined for a > 0
            return graph.func("exp", graph.mul(right, graph.func("log", left)))
        raise fail(f"operator {type(op).__name__} is not allowed")

    def build(node: ast.AST, depth: int) -> int:
        if depth > MAX_DEPTH:
            raise ConfigError(f"{where}: expression nested deeper than {MAX_DEPTH} levels")
        if isinstance(node, ast.Expression):
            return build(node.body, depth)
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise fail(f"literal {node.value!r:.50} is not a real number")
            spelled = ast.get_source_segment(source, node) or ""
            if not _DECIMAL.fullmatch(spelled):
                raise fail(f"the number {spelled[:50]!r} is not written in decimal (write numbers like 2, 0.5 or 1e-3)")
            try:
                return graph.const(float(node.value))
            except OverflowError:
                raise ConfigError(f"{where}: the literal {str(node.value)[:30]}... is beyond any float") from None
        if isinstance(node, ast.Name):
            if node.id in names:
                return names[node.id]
            if node.id in MATH_CONSTANTS:
                return graph.const(MATH_CONSTANTS[node.id])
            raise fail(f"unknown name {node.id!r:.50}")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            # a chain of signs folds iteratively: - - - x is one level
            negate = False
            while isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
                negate ^= isinstance(node.op, ast.USub)
                node = node.operand
            operand = build(node, depth + 1)
            return graph.neg(operand) if negate else operand
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            return binary(node.op, build(node.left, depth + 1), build(node.right, depth + 1))
        if isinstance(node, ast.BinOp):
            # a left-nested chain (a + b + c ...) folds iteratively: a sum of many terms is one level
            spine: list[ast.BinOp] = []
            while isinstance(node, ast.BinOp) and not isinstance(node.op, ast.Pow):
                spine.append(node)
                node = node.left
            acc = build(node, depth + 1)
            for link in reversed(spine):
                acc = binary(link.op, acc, build(link.right, depth + 1))
            return acc
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                raise fail("only calls of whitelisted functions are allowed")
            if node.keywords or len(node.args) != FUNCTIONS[node.func.id]:
                raise fail(f"{node.func.id}() takes exactly one positional argument")
            return graph.func(node.func.id, build(node.args[0], depth + 1))
        raise fail(f"construct {type(node).__name__} is not allowed")

    try:
        return build(tree, 0)
    except RecursionError:
        raise ConfigError(f"{where}: expression nested too deeply (at most {MAX_DEPTH} levels)") from None
    except ConfigError as exc:
        if str(exc).startswith(f"{where}:"):
            raise
        # the graph's own refusals (constant folding, non-finite constants) name no parameter
        raise ConfigError(f"{where}: {exc}") from None


# ------------------------------------------------------------------------------------
# Code generation
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BarrierCheck:
    """Emit ``|node| < limit`` right after ``node`` is computed (``index`` is the paper's i)."""

    node: int
    limit: str
    index: int


#: binary operations written infix, the same in Python and C (used by both code generators)
INFIX = {"add": "+", "mul": "*", "div": "/"}


def _barrier(index: int, z: float, limit: float) -> BarrierCrossedError:
    return BarrierCrossedError(index=index, z=z, L=limit)


def _emit_check(lines: list[str], check: BarrierCheck | None, value: str) -> None:
    if check is not None:
        # `not <` also catches NaN, which must never reach 1/(L^2 - z^2)
        lines.append(f"    if not abs({value}) < {check.limit}:")
        lines.append(f"        raise _barrier({check.index}, {value}, {check.limit})")


def generate_source(
    graph: Graph,
    outputs: Sequence[int],
    arg_groups: Sequence[Sequence[str]],
    *,
    name: str = "f",
    checks: Sequence[BarrierCheck] = (),
) -> str:
    """Straight-line Python source of ``outputs`` as a function of ``arg_groups``.

    Each group becomes one positional argument unpacked into locals (``x1, x2 = s``),
    which is cheaper in CPython than indexing. Checks are placed directly after their
    node, so nothing that depends on it (in particular ``1/(L^2 - z^2)``) can run before.
    """
    group_args = [f"_g{j}" for j in range(len(arg_groups))]
    lines = [f"def {name}({', '.join(group_args)}):"]
    known: set[str] = set()
    for gname, group in zip(group_args, arg_groups, strict=True):
        if len(group) == 1:
            lines.append(f"    ({group[0]},) = {gname}")
        elif group:
            lines.append(f"    {', '.join(group)} = {gname}")
        known.update(group)
    missing = graph.free_vars(outputs) - known
    if missing:
        raise ValueError(f"expressions depend on unbound variables {sorted(missing)}")
    check_at = {c.node: c for c in checks}
    expr_of: dict[int, str] = {}

    def ref(nid: int) -> str:
        return expr_of[nid]

    for nid in graph._topo(list(outputs) + [c.node for c in checks]):
        node = graph.nodes[nid]
        if node.op in ("const", "var"):
            if node.op == "var":
                expr_of[nid] = node.name
            else:
                expr_of[nid] = repr(node.value) if node.value >= 0 else f"({node.value!r})"
            _emit_check(lines, check_at.get(nid), expr_of[nid])
            continue
        if node.op in INFIX:
            rhs = f"{ref(node.args[0])} {INFIX[node.op]} {ref(node.args[1])}"
        elif node.op == "powc":
            p = node.value
            base = ref(node.args[0])
            if p == 2.0:
                rhs = f"{base} * {base}"
            elif p.is_integer():
                rhs = f"{base} ** {p!r}"
            else:
                # float ** float gives a complex number for a negative base; pow() raises instead
                rhs = f"_pow({base}, {p!r})"
        else:
            rhs = f"{node.op}({ref(node.args[0])})"
        tmp = f"_{nid}"
        lines.append(f"    {tmp} = {rhs}")
        expr_of[nid] = tmp
        _emit_check(lines, check_at.get(nid), tmp)
    lines.append(f"    return ({', '.join(ref(o) for o in outputs)},)")
    return "\n".join(lines) + "\n"


def _namespace(vectorized: bool) -> dict[str, Any]:
    if vectorized:
        import numpy as np

        ns: dict[str, Any] = {
            "sin": np.sin,
            "cos": np.cos,
            "tan": np.tan,
            "exp": np.exp,
            "log": np.log,
            "sqrt": np.sqrt,
            "tanh": np.tanh,
            "atan": np.arctan,
            "abs": np.abs,
            "sign": np.sign,
            "_pow": np.power,
        }
    else:
        ns = dict(_MATH_FUNCS)
        ns["_pow"] = math.pow
    ns["_barrier"] = _barrier
    ns["__builtins__"] = {}
    return ns


def compile_function(
    graph: Graph,
    outputs: Sequence[int],
    arg_groups: Sequence[Sequence[str]],
    *,
    name: str = "f",
    checks: Sequence[BarrierCheck] = (),
    vectorized: bool = False,
) -> Callable[..., tuple[Any, ...]]:
    """Compile :func:`generate_source` output into a callable.

    The source is produced by this module from graph nodes (operators, whitelisted
    function names, identifiers it validated and ``repr`` of floats); no config text
    reaches it. ``vectorized=True`` binds the numpy versions of the functions so the
    same code evaluates whole time series at once (barrier checks are then not allowed).
    """
    if vectorized and checks:
        raise ValueError("barrier checks need scalar evaluation")
    src = generate_source(graph, outputs, arg_groups, name=name, checks=checks)
    ns = _namespace(vectorized)
    code = compile(src, f"<sccdc generated {name}>", "exec")
    exec(code, ns)  # noqa: S102 - our own generated straight-line code, see docstring
    fn: Callable[..., tuple[Any, ...]] = ns[name]
    fn.__doc__ = src
    return fn


def compile_box_check(limits: Sequence[float]) -> Callable[[Sequence[float]], bool]:
    """``inside(x)``: every ``|x_i| <= limits[i]``, as straight-line code (false for NaN).

    A loop over the limits costs 3.5x this per call, and the simulator asks every step.
    The source holds ``repr`` of floats only.
    """
    names = [f"v{i}" for i in range(len(limits))]
    tests = " and ".join(f"{-float(lim)!r} <= {v} <= {float(lim)!r}" for v, lim in zip(names, limits, strict=True))
    unpack = f"    ({names[0]},) = x" if len(names) == 1 else f"    {', '.join(names)} = x"
    src = f"def inside(x):\n{unpack}\n    return {tests or 'True'}\n"
    ns: dict[str, Any] = {"__builtins__": {}}
    exec(compile(src, "<sccdc generated box check>", "exec"), ns)  # noqa: S102 - floats only, see docstring
    fn: Callable[[Sequence[float]], bool] = ns["inside"]
    return fn
