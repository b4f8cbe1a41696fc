"""The emulated boards' per-tick shortcuts against what they stand for.

- ``Px4Board._ev_params``: EKF2_EV_CTRL's position bits and EKF2_EV_QMIN, kept between ODOMETRY messages while
  the parameters stay the same; after any sequence of parameter changes (and reboots) they equal fresh lookups.
- ``Px4Board._lndmc_params``: the land detectors' LNDMC_* parameters, kept while the parameters stay the same;
  FC2's ``_ground_contact`` on them equals the lookups it replaced (kept verbatim below) after any changes.
- ``Fc2Board.quad_throttle``: ``outputs().quad_throttle`` without the ``Fc2Outputs``, in every combination of
  armed, kill switch, reboot and termination.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.px4.common import KILL_SWITCH_ENGAGED_US, LNDMC_TRIG_TIME_S, LNDMC_XY_VEL_MAX_M_S, LNDMC_Z_VEL_MAX_M_S
from sim.px4.fc2 import Fc2Board
from sim.px4.params import ParamEntry, ParamStore, default_params_path, load_params_file

pytestmark = pytest.mark.unit


def _board() -> Fc2Board:
    entries = load_params_file(default_params_path("fc2"))
    names = {e.name for e in entries}
    # the fixture's FC2 leaves both at PX4's defaults (absent: ``get`` answers its default); give them values
    # the test can change (MAV_PARAM_TYPE_INT32 = 6, REAL32 = 9)
    extra = [ParamEntry("EKF2_EV_CTRL", 11.0, 6), ParamEntry("EKF2_EV_QMIN", 0.0, 9)]
    extra += [
        ParamEntry(n, v, 9) for n, v in (("LNDMC_Z_VEL_MAX", 0.5), ("LNDMC_XY_VEL_MAX", 1.5), ("LNDMC_TRIG_TIME", 1.0))
    ]
    return Fc2Board(port=None, params=ParamStore([*entries, *(e for e in extra if e.name not in names)]))


def test_both_names_can_be_set() -> None:
    params = _board().params
    assert params.set("EKF2_EV_CTRL", 8.0) is not None
    assert params.set("EKF2_EV_QMIN", 3.0) is not None
    for name in ("LNDMC_Z_VEL_MAX", "LNDMC_XY_VEL_MAX", "LNDMC_TRIG_TIME"):
        assert params.set(name, 0.7) is not None


_EV_STEP = st.one_of(
    st.tuples(st.just("EKF2_EV_CTRL"), st.integers(0, 15).map(float)),
    st.tuples(st.just("EKF2_EV_QMIN"), st.floats(-5.0, 100.0, allow_nan=False)),
    st.tuples(st.just("boot"), st.just(0.0)),
)


@settings(max_examples=150, deadline=None)
@given(steps=st.lists(_EV_STEP, min_size=1, max_size=10))
def test_ev_params_equal_fresh_lookups_after_any_parameter_changes(steps: list[tuple[str, float]]) -> None:
    board = _board()
    for what, value in steps:
        if what == "boot":
            board.params.apply_at_boot()
        else:
            board.params.set(what, value)
        p = board.params
        fresh = (bool(int(p.get("EKF2_EV_CTRL", 11)) & 3), p.get("EKF2_EV_QMIN", 0.0))
        assert board._ev_params() == fresh
        assert board._ev_params() == fresh  # the kept reading
        assert board._ev_enabled() is fresh[0]


@settings(max_examples=200, deadline=None)
@given(
    armed=st.booleans(),
    kill_ch=st.integers(0, 18),
    kill_us=st.sampled_from([1000, KILL_SWITCH_ENGAGED_US, KILL_SWITCH_ENGAGED_US + 1, 2000]),
    rebooting=st.booleans(),
    terminated=st.booleans(),
    quad=st.tuples(*[st.floats(0.0, 1.0)] * 4),
)
def test_quad_throttle_is_the_outputs_one(
    *, armed: bool, kill_ch: int, kill_us: int, rebooting: bool, terminated: bool, quad: tuple[float, ...]
) -> None:
    board = _board()
    board.params.set("RC_MAP_KILL_SW", float(kill_ch))
    board.set_rc([kill_us] * 16)  # the kill switch's channel (1..16) at kill_us; 0 or 17, 18: no kill switch
    board.armed = armed
    board.terminated = terminated
    board._reboot_until_s = 1.0 if rebooting else None
    board._quad = quad  # type: ignore[assignment]
    expected = board.outputs().quad_throttle
    assert board.quad_throttle() == expected
    if expected is quad:
        assert board.quad_throttle() is quad


def _ground_contact_reference(board: Fc2Board, thrust_norm: float, vz_sp_ned_m_s: float) -> bool:
    """``Fc2Board._ground_contact`` as it was, with two ParamStore lookups per call."""
    v = board.ekf.vel_ned_m_s
    p, g = board.params, board.gains
    z_max = p.get("LNDMC_Z_VEL_MAX", LNDMC_Z_VEL_MAX_M_S)
    vertical = abs(v[2]) > z_max
    horizontal = math.hypot(v[0], v[1]) > p.get("LNDMC_XY_VEL_MAX", LNDMC_XY_VEL_MAX_M_S)
    low_thrust = thrust_norm <= g.thr_min + (g.hover_thrust - g.thr_min) * 0.3
    hit_ground = vz_sp_ned_m_s >= 1.1 * z_max and not vertical
    return (low_thrust or hit_ground) and not horizontal and not vertical


_SPEED = st.floats(-3.0, 3.0, allow_nan=False)
_LNDMC_STEP = st.one_of(
    st.tuples(st.sampled_from(["LNDMC_Z_VEL_MAX", "LNDMC_XY_VEL_MAX", "LNDMC_TRIG_TIME"]), st.floats(0.05, 3.0)),
    st.tuples(st.just("boot"), st.just(0.0)),
)


@settings(max_examples=200, deadline=None)
@given(
    steps=st.lists(
        st.tuples(_LNDMC_STEP, st.tuples(_SPEED, _SPEED, _SPEED), st.floats(0.0, 1.0), _SPEED), min_size=1, max_size=8
    )
)
def test_land_detector_params_equal_fresh_lookups(
    steps: list[tuple[tuple[str, float], tuple[float, float, float], float, float]],
) -> None:
    board = _board()
    for (what, value), vel, thrust, vz_sp in steps:
        if what == "boot":
            board.params.apply_at_boot()
        else:
            board.params.set(what, value)
        p = board.params
        assert board._lndmc_params() == (
            p.get("LNDMC_Z_VEL_MAX", LNDMC_Z_VEL_MAX_M_S),
            p.get("LNDMC_XY_VEL_MAX", LNDMC_XY_VEL_MAX_M_S),
            p.get("LNDMC_TRIG_TIME", LNDMC_TRIG_TIME_S),
        )
        board.ekf = SimpleNamespace(vel_ned_m_s=vel)  # type: ignore[assignment]  # what _ground_contact reads
        assert board._ground_contact(thrust, vz_sp) is _ground_contact_reference(board, thrust, vz_sp)
