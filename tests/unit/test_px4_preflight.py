"""The preflight parameter check and the parameter fetch state machine (pure)."""

from __future__ import annotations

import pytest

from spero_onboard.px4.board import BoardIdentity, BoardKind
from spero_onboard.px4.params import (
    ParamSpec,
    ParamType,
    default_param_file,
    encode_param_value,
    load_params,
    to_values,
)
from spero_onboard.px4.preflight import FetchState, ParamFetch, ParamStatus, check_params

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def fc1() -> list[ParamSpec]:
    return load_params(default_param_file(1))


def test_board_matching_its_file_passes(fc1: list[ParamSpec]) -> None:
    report = check_params(fc1, to_values(fc1), fc=1)
    assert report.ok
    assert not report.arming_refused
    assert report.checked == len(fc1)


@pytest.mark.parametrize(
    ("name", "bad"),
    [("EKF2_EV_CTRL", 0), ("EKF2_GPS_CTRL", 7), ("PWM_MAIN_FUNC3", 0), ("EKF2_MAG_TYPE", 0)],
)
def test_wrong_essential_parameter_is_named_and_refuses_arming(fc1: list[ParamSpec], name: str, bad: float) -> None:
    actual = to_values(fc1) | {name: bad}
    report = check_params(fc1, actual, fc=1)
    assert [m.name for m in report.mismatches] == [name]
    assert report.arming_refused
    assert report.mismatches[0].actual == bad
    lines = report.statustext_lines()
    assert lines[0] == "FC1 params: ARMING REFUSED"
    assert any(name in line for line in lines)
    assert all(len(line) <= 50 for line in lines)


def test_wrong_non_essential_parameter_warns_but_does_not_refuse() -> None:
    fc2 = load_params(default_param_file(2))
    report = check_params(fc2, to_values(fc2) | {"MPC_XY_P": 0.5}, fc=2)
    assert [m.name for m in report.mismatches] == ["MPC_XY_P"]
    assert not report.arming_refused
    assert report.as_dict()["mismatches"] == [
        {
            "name": "MPC_XY_P", "expected": 0.95, "actual": 0.5, "essential": False, "status": "DIFFERS",
            "error": False, "why": report.mismatches[0].why,
        }
    ]  # fmt: skip


def test_every_differing_parameter_is_named(fc1: list[ParamSpec]) -> None:
    actual = to_values(fc1) | {"EKF2_EV_CTRL": 15, "MAV_1_RATE": 1200, "PWM_MAIN_MAX1": 1900}
    del actual["EKF2_HGT_REF"]
    report = check_params(fc1, actual, fc=1)
    assert {m.name for m in report.mismatches} == {"EKF2_EV_CTRL", "MAV_1_RATE", "PWM_MAIN_MAX1", "EKF2_HGT_REF"}
    missing = next(m for m in report.mismatches if m.name == "EKF2_HGT_REF")
    assert missing.missing
    assert "not read" in missing.describe()
    assert {m.name for m in report.essential_wrong} == {"EKF2_EV_CTRL", "EKF2_HGT_REF"}


def test_fetch_requests_retries_and_completes() -> None:
    f = ParamFetch(("A", "B", "C"), interval_s=0.5, retries=3, timeout_s=10.0, per_tick=2)
    assert f.due(0.0) == ["A", "B"]
    assert f.due(0.1) == ["C"]
    assert f.due(0.2) == []  # nothing due inside the interval
    assert f.on_param_value("A", encode_param_value(11, ParamType.INT32), 6)
    assert f.values["A"] == 11
    assert f.due(0.5) == ["B"]  # A answered, C not yet due again
    assert f.due(0.6) == ["C"]
    f.on_param_value("B\x00\x00", 0.95, 9)
    f.on_param_value("C", encode_param_value(-1, ParamType.INT32), 6)
    assert f.state is FetchState.DONE
    assert f.values == {"A": 11, "B": 0.95, "C": -1}
    assert f.due(1.0) == []


def test_fetch_gives_up_on_a_silent_name_after_its_retries() -> None:
    f = ParamFetch(("A", "B"), interval_s=1.0, retries=2, timeout_s=100.0)
    f.due(0.0)
    f.on_param_value("A", 1.0, 9)
    assert f.due(1.0) == ["B"]
    assert f.due(2.0) == []  # two requests sent: given up
    assert f.state is FetchState.TIMED_OUT
    assert f.missing == ("B",)


def test_fetch_overall_timeout_and_unknown_names() -> None:
    f = ParamFetch(("A",), interval_s=1.0, retries=100, timeout_s=5.0)
    f.due(0.0)
    assert not f.on_param_value("OTHER", 1.0, 9)
    assert f.unknown_received == 1
    assert f.state is FetchState.RUNNING
    assert f.due(5.0) == []
    assert f.state is FetchState.TIMED_OUT


def test_fetch_restart_forgets_old_values() -> None:
    f = ParamFetch(("A",))
    f.due(0.0)
    f.on_param_value("A", 1.0, 9)
    assert f.state is FetchState.DONE
    f.start(10.0)
    assert f.state is FetchState.RUNNING
    assert f.values == {}
    assert f.due(10.0) == ["A"]


BOARD_ONLY_FC1 = (
    "MAV_1_CONFIG",
    "SER_TEL2_BAUD",
    *(f"PWM_MAIN_{k}{n}" for k in ("MIN", "MAX", "DIS") for n in range(1, 7)),
)


def test_board_only_names_are_not_applicable_on_sitl_but_errors_on_a_real_or_unknown_board(
    fc1: list[ParamSpec],
) -> None:
    sitl_values = {k: v for k, v in to_values(fc1).items() if k not in BOARD_ONLY_FC1}
    sitl = check_params(fc1, sitl_values, fc=1, board=BoardKind.SITL, unknown=BOARD_ONLY_FC1)
    assert sitl.ok
    assert not sitl.arming_refused
    assert set(sitl.not_applicable) == set(BOARD_ONLY_FC1)
    for kind in (BoardKind.PIXHAWK_6X, BoardKind.UNKNOWN, BoardKind.OTHER_HARDWARE):
        real = check_params(fc1, sitl_values, fc=1, board=kind)
        assert real.arming_refused, kind
        assert {m.name for m in real.errors} == set(BOARD_ONLY_FC1)
        assert "FC1! MAV_1_CONFIG=not read want 102" in real.statustext_lines()
        assert "FC1! PWM_MAIN_DIS4=not read want 1500" in real.statustext_lines()  # not essential: still an error


def test_a_name_the_board_does_not_know_is_an_error_even_when_not_essential() -> None:
    typo = [ParamSpec("VT_ARSP_TRNS", 20.0, ParamType.REAL32), ParamSpec("MPC_XY_P", 0.95, ParamType.REAL32)]
    for board in (BoardKind.SITL, BoardKind.PIXHAWK_6X):
        report = check_params(typo, {"MPC_XY_P": 0.95}, fc=2, board=board, unknown=["VT_ARSP_TRNS"])
        assert report.arming_refused
        (m,) = report.errors
        assert m.status is ParamStatus.UNKNOWN
        assert "FC2! VT_ARSP_TRNS unknown to the board" in report.statustext_lines()
        silent = check_params(typo, {"MPC_XY_P": 0.95}, fc=2, board=board)  # PX4 <= v1.16: no answer at all
        assert [m.status for m in silent.errors] == [ParamStatus.NOT_READ]


def test_reboot_pending_parameter_is_not_ok_until_the_board_reboots(fc1: list[ParamSpec]) -> None:
    report = check_params(fc1, to_values(fc1), fc=1, reboot_pending=["EKF2_HGT_REF", "MPC_XY_P"])
    (m,) = report.mismatches  # a name not in the file is not reported
    assert m.name == "EKF2_HGT_REF"
    assert m.status is ParamStatus.REBOOT_NEEDED
    assert report.arming_refused  # essential: does not act yet
    assert "FC1! EKF2_HGT_REF=3 set, reboot needed" in report.statustext_lines()


def test_sitl_runs_its_own_standard_vtol_airframe() -> None:
    fc2 = load_params(default_param_file(2))
    on_sitl = to_values(fc2) | {"SYS_AUTOSTART": 10043}  # sihsim_standard_vtol
    assert check_params(fc2, on_sitl, fc=2, board=BoardKind.SITL).ok
    assert [m.name for m in check_params(fc2, on_sitl, fc=2, board=BoardKind.PIXHAWK_6X).errors] == ["SYS_AUTOSTART"]
    quad = to_values(fc2) | {"SYS_AUTOSTART": 10040}  # sihsim_quadx: not a VTOL
    assert check_params(fc2, quad, fc=2, board=BoardKind.SITL).arming_refused


def test_board_identity_from_autopilot_version() -> None:
    assert BoardIdentity(1, 0, 0).kind is BoardKind.SITL
    assert BoardIdentity(0x35, 0x3185, 0x35).kind is BoardKind.PIXHAWK_6X
    assert BoardIdentity(0x11, 0x26AC, 0x11).kind is BoardKind.OTHER_HARDWARE
    assert BoardIdentity(0, 0, 0).kind is BoardKind.OTHER_HARDWARE  # not SITL's exact answer: a real board


def test_fetch_takes_param_error_as_an_answer() -> None:
    f = ParamFetch(("A", "B"), interval_s=0.5, retries=5)
    f.due(0.0)
    assert f.on_param_error("B\x00", 1)
    f.on_param_value("A", 1.0, 9)
    assert f.state is FetchState.DONE  # no retries for B: the board said it has no such name
    assert f.unknown == {"B"}
    assert not f.on_param_error("OTHER", 1)
