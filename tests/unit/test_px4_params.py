"""The shipped parameter files and the QGC format reader/writer."""

from __future__ import annotations

from pathlib import Path

import pytest

from spero_onboard.errors import ConfigError
from spero_onboard.px4.params import (
    ParamType,
    as_mapping,
    decode_param_value,
    default_param_file,
    encode_param_value,
    essential_names,
    format_value,
    load_params,
    parse_params,
    values_equal,
    write_params,
)

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[2]
VISION_ONLY = {
    "EKF2_EV_CTRL": 11,
    "EKF2_GPS_CTRL": 0,
    "EKF2_HGT_REF": 3,
    "EKF2_BARO_CTRL": 0,
    "EKF2_MAG_TYPE": 5,
    "EKF2_RNG_CTRL": 0,
}


@pytest.mark.parametrize("fc", [1, 2])
def test_shipped_file_has_vision_only_ekf_link_and_kill(fc: int) -> None:
    specs = as_mapping(load_params(default_param_file(fc)))
    for name, value in VISION_ONLY.items():
        assert specs[name].value == value, name
        assert specs[name].essential, name
    assert specs["MAV_SYS_ID"].value == fc
    assert all(s.sysid == fc for s in specs.values())
    assert specs["MAV_1_CONFIG"].value == 102
    assert specs["MAV_1_MODE"].value == 2
    assert specs["SER_TEL2_BAUD"].value == 921600
    assert specs["RC_MAP_KILL_SW"].value == 5
    assert all(s.why for s in specs.values()), "every parameter says what it is for"


def test_fc1_maps_actuator_sets_1_to_6_and_a_neutral_disarmed_rotor() -> None:
    specs = as_mapping(load_params(default_param_file(1)))
    for n in range(1, 7):
        func = specs[f"PWM_MAIN_FUNC{n}"]
        assert func.value == 300 + n
        assert func.essential
        assert func.type is ParamType.INT32
        assert specs[f"PWM_MAIN_MIN{n}"].value < specs[f"PWM_MAIN_MAX{n}"].value
    lo, hi = specs["PWM_MAIN_MIN1"].value, specs["PWM_MAIN_MAX1"].value
    assert specs["PWM_MAIN_DIS1"].value == (lo + hi) / 2  # a 3D ESC's neutral, not full reverse


def test_fc2_carries_the_paper_gains_and_quadchute_land() -> None:
    specs = as_mapping(load_params(default_param_file(2)))
    expected = {
        "MPC_XY_P": 0.95,
        "MPC_XY_VEL_P_ACC": 1.8,
        "MPC_XY_VEL_I_ACC": 0.4,
        "MPC_XY_VEL_D_ACC": 0.2,
        "MPC_Z_P": 1.0,
        "MPC_Z_VEL_P_ACC": 4.0,
        "MPC_Z_VEL_I_ACC": 2.0,
        "MPC_Z_VEL_MAX_UP": 3.0,
        "MPC_Z_VEL_MAX_DN": 1.5,
        "MC_ROLL_P": 6.5,
        "MC_ROLLRATE_D": 0.003,
        "MC_YAWRATE_P": 0.2,
        "FW_PR_P": 0.08,
        "COM_QC_ACT": 1,
        "SYS_AUTOSTART": 13000,
    }
    for name, value in expected.items():
        assert specs[name].value == pytest.approx(value), name
    assert "SYS_AUTOSTART" in essential_names(specs.values())
    assert "MPC_XY_P" not in essential_names(specs.values())


@pytest.mark.parametrize("fc", [1, 2])
def test_top_level_mirror_is_identical(fc: int) -> None:
    assert (REPO / "px4" / f"fc{fc}.params").read_bytes() == default_param_file(fc).read_bytes()


@pytest.mark.parametrize("fc", [1, 2])
def test_write_then_parse_round_trips(fc: int) -> None:
    specs = load_params(default_param_file(fc))
    assert parse_params(write_params(specs)) == specs


def test_parse_reports_every_bad_line_with_its_number() -> None:
    text = "1\t1\tGOOD\t1\t6\n1\t1\tBADTYPE\t1\t4\n1\t1\tFRAC\t1.5\t6\nonly three fields\n1\t1\tGOOD\t2\t6\n"
    with pytest.raises(ConfigError) as info:
        parse_params(text, source="x.params")
    problems = info.value.problems
    assert len(problems) == 4
    assert any("x.params:2" in p and "BADTYPE" in p for p in problems)
    assert any("x.params:3" in p and "FRAC" in p for p in problems)
    assert any("x.params:4" in p for p in problems)
    assert any("x.params:5" in p and "twice" in p for p in problems)


def test_essential_marker_applies_only_to_the_next_named_line() -> None:
    text = "# A (essential): needed\n1\t1\tA\t1\t6\n# B: tuning\n1\t1\tB\t0.5\t9\n1\t1\tC\t2\t6\n"
    specs = as_mapping(parse_params(text))
    assert specs["A"].essential
    assert specs["A"].why == "needed"
    assert not specs["B"].essential
    assert specs["B"].why == "tuning"
    assert not specs["C"].essential
    assert specs["C"].why == ""


def test_bytewise_int_encoding_round_trips_and_differs_from_numeric() -> None:
    raw = encode_param_value(921600, ParamType.INT32)
    assert raw != 921600.0
    assert decode_param_value(raw, ParamType.INT32) == 921600
    assert decode_param_value(encode_param_value(0.95, ParamType.REAL32), ParamType.REAL32) == pytest.approx(0.95)


def test_values_equal_at_float32_precision() -> None:
    spec = parse_params("1\t1\tX\t0.95\t9\n")[0]
    assert values_equal(spec, 0.949999988079071)
    assert not values_equal(spec, 0.96)
    assert not values_equal(spec, float("nan"))
    assert format_value(spec) == "0.95"
