"""Configuration: every bad input gives a clear error naming the parameter and the range."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.errors import ConfigError
from sccdc_controller.core.simulate import build_loop
from sccdc_controller.examples import chain_params, make_config, params_yaml

from conftest import EXAMPLES, ROOT


@pytest.mark.parametrize(
    ("change", "expect"),
    [
        ({"sccdc.k": [1.0]}, "sccdc.k has 1 elements; expected the plant order n = 2"),
        ({"plant.k_c": [1.0, -2.0]}, "plant.k_c[1] = -2.0 is outside the valid range (0, 1e+12]"),
        ({"plant.k_c": [1.0, 0.0]}, "plant.k_c[1] = 0.0 is outside the valid range"),
        ({"sccdc.L": [float("nan"), 1.0]}, "sccdc.L[0] = nan: not finite"),
        ({"eso.omega": [float("inf"), 1.0]}, "eso.omega[0] = inf: not finite"),
        ({"dt_s": "fast"}, "dt_s = 'fast': expected a number"),
        ({"plant.order": 2.5}, "plant.order = 2.5: expected an integer"),
        ({"eso.kind": ["eso2", "kalman"]}, "eso.kind[1] = 'kalman': expected one of none, eso2, eso3"),
        ({"sccdc.gain": [1.0, 1.0]}, "unknown parameter 'sccdc.gain'"),
        ({"plant.constants.x1": 2.0}, "constant names must be identifiers of at most 64 characters other than"),
        ({"controller.law": "lqr"}, "controller.law = 'lqr': expected one of sccdc"),
    ],
)
def test_bad_values_are_refused_with_the_parameter_and_range_named(change: dict, expect: str) -> None:
    with pytest.raises(ConfigError) as err:
        make_config(chain_params(2, **change))
    assert expect in str(err.value)


def test_a_real_time_recorder_history_shorter_than_two_takes_is_refused_naming_both_parameters() -> None:
    # 1 kHz, a take every 10 ms: 10 samples of each topic reach the recorder between takes
    base = {"timing.mode": "realtime", "dt_s": 1e-3, "bag.take_period_s": 0.01}
    with pytest.raises(ConfigError) as err:
        make_config(chain_params(2, **base, **{"realtime.recorder_depth": 19}))
    text = str(err.value)
    assert "realtime.recorder_depth = 19" in text and "bag.take_period_s = 0.01" in text
    assert "realtime.recorder_depth >= 20" in text and "bag.take_period_s <= 0.009" in text
    make_config(chain_params(2, **base, **{"realtime.recorder_depth": 20}))
    # a recorder woken by each message, and lockstep (keep-all), need no depth
    make_config(chain_params(2, **{**base, "bag.take_period_s": 0.0}, **{"realtime.recorder_depth": 1}))
    make_config(chain_params(2, **{**base, "timing.mode": "lockstep"}, **{"realtime.recorder_depth": 1}))


def test_missing_required_parameter_is_named() -> None:
    params = chain_params(2)
    del params["sccdc.L"]
    with pytest.raises(ConfigError, match=r"missing required parameter 'sccdc.L'"):
        make_config(params)


@pytest.mark.parametrize(
    ("field", "text", "expect"),
    [
        ("plant.G", ["__import__('os').system('id')", "0"], "plant.G[0]"),
        ("plant.mu", ["1", "x3"], "unknown name 'x3'"),
        ("plant.G", ["x2", "0"], "channel 1 may use x1..x1"),
        ("plant.mu", ["1", "0"], "identically 0"),
        ("reference.x1d", "x1", "reference.x1d"),
    ],
)
def test_plant_expressions_are_parsed_safely_and_checked_for_strict_feedback(
    field: str, text: object, expect: str
) -> None:
    cfg = make_config(chain_params(2, **{field: text}))
    with pytest.raises(ConfigError) as err:
        build_loop(cfg, "sccdc")
    assert expect in str(err.value)


def test_params_file_layout_merges_node_blocks_and_reads_yaml12_floats(tmp_path: Path) -> None:
    text = (EXAMPLES / "example1.yaml").read_text().replace("dt_s: 1.0e-4", "dt_s: 1e-4")
    text += "controller:\n  ros__parameters:\n    controller:\n      law: fnrcdc\n"
    text = text.replace("    controller:\n      law: sccdc\n", "")
    path = tmp_path / "ex.yaml"
    path.write_text(text)
    cfg = cfgmod.load(path)
    assert cfg.dt_s == 1e-4
    assert cfg.controller.law == "fnrcdc"


#: scalars PyYAML (YAML 1.1) and rcl's parameter parser once typed differently, and the usual ones
_SPELLINGS = ("1:30", "1_000", "0b101", "0x10", "0X1f", "-0x10", "010", "-010", "08", "09.5", "yes", "on", "y",
              "N", "False", "1e3", "1.5e4", "1e-4", "-2.", ".5", "+5", "0", "2026-12-19", "fast", ".inf", "-.inf",
              "0x1p3", "0x1.8", "inf", "-Infinity", "nan", "info",
              # beyond int64 (rcl's strtod then reads the text) and out of the doubles' range (a string)
              "12345678901234567890", "9223372036854775808", "-9223372036854775808", "0xffffffffffffffffffff",
              "0777777777777777777777777", "1" * 400, "1e99999", "-1e99999", "0x1p99999", "1e-310", "1e-400",
              "0x1p-99999", "0.0e-999", "0e5", "2.2250738585072014e-308", "0x1p-1074")
_RCL_PROBE = """
import json, sys
import rclpy
from rclpy.node import Node
rclpy.init(args=sys.argv)
node = Node("probe", automatically_declare_parameters_from_overrides=True)
print(json.dumps({n: [p.type_.name, repr(p.value)] for n, p in node.get_parameters_by_prefix("probe").items()}))
"""


def test_params_file_scalars_are_typed_as_rcls_parser_types_them(tmp_path: Path) -> None:
    # the nodes take their values from rcl's parser and the offline tools from ours: a scalar
    # typed differently (PyYAML reads 1:30 as 90, rcl as a string) would run another loop
    path = tmp_path / "p.yaml"
    path.write_text("probe:\n  ros__parameters:\n    probe:\n"
                    + "".join(f"      p{i}: {t}\n" for i, t in enumerate(_SPELLINGS)))
    out = subprocess.run([sys.executable, "-c", _RCL_PROBE, "--ros-args", "--params-file", str(path)],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    rcl = json.loads(out.strip().splitlines()[-1])
    kinds = {"INTEGER": int, "DOUBLE": float, "BOOL": bool, "STRING": str}
    for i, text in enumerate(_SPELLINGS):
        kind, value = rcl[f"p{i}"]
        ours = cfgmod.load_yaml(text, "p")
        assert type(ours) is kinds[kind] and repr(ours) == value, (text, kind, value, ours)


def test_a_params_file_written_by_params_yaml_reads_back_as_written() -> None:
    # YAML 1.1's writer left 1e3, y and nan unquoted, which the reader types as a number and a boolean
    values = {"reference.x1d": "1e-1", "plant.mu": [*_SPELLINGS, 1e-5, 3, float("inf"), True],
              "plant.G": ["a*x1", "0.5"]}
    read = cfgmod.parse_params_text(params_yaml(values), "<written>")
    assert repr(read) == repr(values)


def test_conflicting_node_blocks_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "ex.yaml"
    path.write_text((EXAMPLES / "example1.yaml").read_text()
                    + "controller:\n  ros__parameters:\n    dt_s: 0.001\n")
    with pytest.raises(ConfigError, match="set differently in two node blocks"):
        cfgmod.load(path)


def test_set_overrides_by_dotted_name_with_yaml_values() -> None:
    cfg = cfgmod.load(EXAMPLES / "example1.yaml", ["sccdc.b=[0.0003,0.1]", "duration_s=2e-1"])
    assert cfg.sccdc.b == (0.0003, 0.1)
    assert cfg.duration_s == 0.2
    with pytest.raises(ConfigError, match=r"unknown parameter 'sccdc\.kk'; did you mean sccdc\.k"):
        cfgmod.load(EXAMPLES / "example1.yaml", ["sccdc.kk=[1,2]"])
    with pytest.raises(ConfigError, match="expected NAME=VALUE"):
        cfgmod.load(EXAMPLES / "example1.yaml", ["sccdc.k"])


def test_every_parameter_has_a_description_and_a_range() -> None:
    for p in (*cfgmod.SCHEMA, cfgmod.CONSTANT_PARAM):
        assert p.description
        if p.kind in ("double", "integer", "double_array"):
            assert p.lo > float("-inf") and p.hi < float("inf"), p.name


def test_the_parameter_reference_in_docs_is_the_schema() -> None:
    from sccdc_controller import cli

    doc = (ROOT / cli.PARAMS_DOC).read_text(encoding="utf-8")
    assert doc == cli.params_markdown(), f"regenerate: bin/sccdc params --markdown > {cli.PARAMS_DOC}"
    for p in cfgmod.SCHEMA:  # every declared name is documented, with its range
        assert f"| `{p.name}` |" in doc
