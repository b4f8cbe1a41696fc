"""Every line of both shipped parameter files against PX4's own parameter metadata (min, max, enum values,
bitmask, type), from the trimmed fixture spero_onboard/px4/data/px4_metadata.json (PX4's generated SITL
metadata + the real boards' PWM and serial definitions; source, version and licence in its header)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spero_onboard.px4 import metadata as md
from spero_onboard.px4.params import ParamType, default_param_file, load_params

pytestmark = pytest.mark.unit

_REPO = Path(__file__).resolve().parents[2]
# PX4's reference data sits in shared/ beside the checkout (a worktree is one level deeper)
REFERENCE = next(
    (p for p in (_REPO.parent / "shared" / "reference" / "px4", _REPO.parent.parent / "shared" / "reference" / "px4")
     if (p / "sitl_parameters.json").is_file()),
    _REPO.parent / "shared" / "reference" / "px4",
)  # fmt: skip


def _lines() -> list[tuple[int, str, float, ParamType]]:
    return [(fc, s.name, s.value, s.type) for fc in (1, 2) for s in load_params(default_param_file(fc))]


def test_fixture_names_its_source_version_and_licence() -> None:
    prov = md.provenance()
    assert "PX4-Autopilot" in prov["source"]
    assert "02e73e3" in prov["px4_version"]
    assert "BSD-3-Clause" in prov["licence"]
    licence = Path(md.__file__).parent / "data" / "LICENSE-PX4"
    assert "Redistribution and use in source and binary forms" in licence.read_text()


def test_every_line_of_both_files_is_within_px4s_declaration() -> None:
    lines = _lines()
    assert len(lines) == 120  # 40 + 80: every line is checked, none skipped
    problems = [f"fc{fc}: {p}" for fc, name, value, ptype in lines for p in md.check_value(name, value, ptype)]
    assert problems == []


@pytest.mark.parametrize(
    ("name", "value", "ptype", "fragment"),
    [
        ("PWM_MAIN_DIS4", 0, ParamType.INT32, "below PX4's minimum 800"),  # the old file's "no pulse"
        ("MC_ROLLRATE_D", 0.02, ParamType.REAL32, "above PX4's maximum 0.01"),
        ("EKF2_HGT_REF", 7, ParamType.INT32, "not one of PX4's values"),
        ("EKF2_EV_CTRL", 16, ParamType.INT32, "above PX4's maximum 15"),
        ("EKF2_GPS_CTRL", -1, ParamType.INT32, "sets bits PX4 does not define"),
        ("MC_ROLL_P", 6.5, ParamType.INT32, "PX4 declares REAL32"),
        ("RC_MAP_KILL_SW", 5.5, ParamType.INT32, "not an integer"),
        ("VT_ARSP_TRNS", 20.0, ParamType.REAL32, "not a PX4 parameter"),  # the typo
        ("SER_TEL2_BAUD", 921601, ParamType.INT32, "not one of PX4's values"),
    ],
)
def test_a_value_outside_the_declaration_is_named(name: str, value: float, ptype: ParamType, fragment: str) -> None:
    problems = md.check_value(name, value, ptype)
    assert any(fragment in p for p in problems), problems


def test_board_only_and_reboot_required_names_are_px4s() -> None:
    for name in ("MAV_1_CONFIG", "SER_TEL2_BAUD", "PWM_MAIN_MIN1", "PWM_MAIN_MAX6", "PWM_MAIN_DIS3"):
        assert md.board_only(name), name
    for name in ("PWM_MAIN_FUNC1", "MAV_1_MODE", "EKF2_EV_CTRL", "SYS_AUTOSTART"):
        assert not md.board_only(name), name  # SITL has these
    for name in ("SYS_AUTOSTART", "EKF2_HGT_REF", "EKF2_MAG_TYPE", "EKF2_EV_DELAY", "MAV_SYS_ID", "MAV_1_MODE"):
        assert md.reboot_required(name), name  # the list, as PX4 marks them
    assert not md.reboot_required("MC_ROLL_P")


@pytest.mark.skipif(not (REFERENCE / "sitl_parameters.json").is_file(), reason="PX4 reference data not beside the repo")
def test_fixture_is_exactly_the_trim_of_px4s_metadata() -> None:
    names = [name for _fc, name, _v, _t in _lines()]
    fresh = md.trim(REFERENCE, names, px4_version=md.provenance()["px4_version"], extra=md.EXTRA_NAMES)
    shipped = json.loads((Path(md.__file__).parent / "data" / md.METADATA_FILE).read_text())
    assert fresh == shipped
