"""Safe parsing, exact differentiation and code generation of the expression graph."""

from __future__ import annotations

import math
import warnings

import pytest

from sccdc_controller.core.errors import BarrierCrossedError, ConfigError
from sccdc_controller.core.expr import BarrierCheck, Graph, compile_function, parse


def _names(g: Graph, *names: str) -> dict[str, int]:
    return {n: g.var(n) for n in names}


@pytest.mark.parametrize(
    "text",
    [
        "__import__('os').system('true')",
        "x1.__class__",
        "open('/etc/passwd')",
        "[x1 for x1 in (1,)]",
        "lambda: 1",
        "x1 if x1 else 2",
        "'abc'",
        "sin(x1, x1)",
        "sin(x=1)",
        "exec('1')",
        "x1; x1",
        "x1 < 2",
        "True",
        "x1[0]",
        "getattr(x1, 'real')",
    ],
)
def test_parser_refuses_code_and_unknown_constructs(text: str) -> None:
    g = Graph()
    with pytest.raises(ConfigError) as err:
        parse(text, g, _names(g, "x1"), "plant.G[0]")
    assert "plant.G[0]" in str(err.value)


def test_parser_accepts_the_whitelist_and_evaluates_like_math() -> None:
    g = Graph()
    names = _names(g, "x1", "t")
    node = parse("0.1*x1**2 + sin(pi*t) - exp(-x1)/sqrt(2 + x1) + tanh(x1)*atan(t) + abs(-x1)", g, names, "e")
    fn = compile_function(g, [node], (("x1", "t"),))
    x1, t = 0.7, 1.3
    want = (0.1 * x1**2 + math.sin(math.pi * t) - math.exp(-x1) / math.sqrt(2 + x1)
            + math.tanh(x1) * math.atan(t) + abs(-x1))
    assert fn((x1, t))[0] == pytest.approx(want, rel=1e-14)


@pytest.mark.parametrize("text", ["0x1", "3*0b1", "0o7 + x1", "1_000*x1"])
def test_numbers_not_written_in_decimal_are_refused_naming_the_spelling(text: str) -> None:
    # Python reads "0x1" as the number 1; in a model it is far likelier a mistyped 0*x1
    g = Graph()
    with pytest.raises(ConfigError, match="not written in decimal") as err:
        parse(text, g, _names(g, "x1"), "plant.G[0]")
    assert "plant.G[0]" in str(err.value)


@pytest.mark.parametrize("text, want", [("1e3*x1", 1e3 * 0.7), (".5*x1", 0.35), ("2.*x1", 1.4), ("1E-3", 1e-3),
                                        ("(2)*x1", 1.4)])
def test_decimal_spellings_of_numbers_are_read_as_python_reads_them(text: str, want: float) -> None:
    g = Graph()
    node = parse(text, g, _names(g, "x1"), "e")
    assert compile_function(g, [node], (("x1",),))((0.7,))[0] == pytest.approx(want, rel=1e-15)


@pytest.mark.parametrize("text", ["1if x1 else 2", "1_0x1", "x1 is 1"])
def test_texts_the_python_parser_warns_of_raise_a_config_error_and_print_no_warning(text: str) -> None:
    g = Graph()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning that escaped parse would fail the test here
        with pytest.raises(ConfigError) as err:
            parse(text, g, _names(g, "x1"), "plant.G[0]")
    assert "plant.G[0]" in str(err.value)


def test_exact_derivatives_agree_with_central_differences() -> None:
    g = Graph()
    names = _names(g, "x", "y")
    f = parse("sin(x*y)**3 / (1 + x**2) + log(2 + cos(y)) * sqrt(1 + x*x*y*y) + x**y", g, names, "f")
    dfx, dfy = g.diff(f, names["x"]), g.diff(f, names["y"])
    dfxy = g.diff(dfx, names["y"])
    fn = compile_function(g, [f, dfx, dfy, dfxy], (("x", "y"),))
    x, y, h = 0.8, 1.7, 1e-5
    _val, dx, dy, dxy = fn((x, y))

    def f0(a: float, b: float) -> float:
        return float(fn((a, b))[0])

    assert dx == pytest.approx((f0(x + h, y) - f0(x - h, y)) / (2 * h), rel=1e-8)
    assert dy == pytest.approx((f0(x, y + h) - f0(x, y - h)) / (2 * h), rel=1e-8)
    h2 = 1e-4
    fd_xy = (f0(x + h2, y + h2) - f0(x + h2, y - h2) - f0(x - h2, y + h2)
             + f0(x - h2, y - h2)) / (4 * h2 * h2)
    assert dxy == pytest.approx(fd_xy, rel=1e-6)


def test_hash_consing_shares_repeated_subexpressions() -> None:
    g = Graph()
    names = _names(g, "x")
    a = parse("sin(x)*sin(x) + sin(x)", g, names, "a")
    b = parse("sin(x) + sin(x)*sin(x)", g, names, "b")
    assert a == b  # commutative canonical order makes both the same node
    assert g.count([a]) == 3  # sin, mul, add


def test_barrier_check_raises_before_the_barrier_term_is_evaluated() -> None:
    g = Graph()
    z, L = g.var("z"), g.var("L")
    blf_grad = g.div(z, g.sub(g.mul(L, L), g.mul(z, z)))
    fn = compile_function(g, [blf_grad], (("z", "L"),), checks=[BarrierCheck(z, "L", 1)])
    assert fn((0.5, 1.0))[0] == pytest.approx(0.5 / 0.75)
    for bad in (1.0, -1.5, math.nan, math.inf):
        with pytest.raises(BarrierCrossedError) as err:
            fn((bad, 1.0))
        assert err.value.index == 1 and "barrier crossed" in str(err.value)


def test_graph_cache_round_trip_preserves_values() -> None:
    g = Graph()
    names = _names(g, "x")
    f = parse("exp(sin(x))/(1+x**2)", g, names, "f")
    df = g.diff(f, names["x"])
    g2 = Graph.from_json(g.to_json())
    fn1 = compile_function(g, [f, df], (("x",),))
    fn2 = compile_function(g2, [f, df], (("x",),))
    assert fn1((0.3,)) == fn2((0.3,))


def test_corrupt_graph_cache_is_rejected() -> None:
    rows = [*Graph().to_json(), ["__import__", [0], 0.0, ""]]
    with pytest.raises(ValueError, match="corrupt"):
        Graph.from_json(rows)
