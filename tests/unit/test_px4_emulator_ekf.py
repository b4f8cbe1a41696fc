"""The EKF stand-in's external-vision rules (SPEC section 3), pure."""

from __future__ import annotations

import pytest

from sim.px4.ekf import MAV_ESTIMATOR_TYPE_MOCAP, EkfStandIn
from sim.px4.params import ParamFileError, ParamStore, decode_bytewise, encode_bytewise, parse_params_text

pytestmark = pytest.mark.unit

Q = (1.0, 0.0, 0.0, 0.0)
STILL = ((0.0, 0.0, 0.0), Q, (0.0, 0.0, 0.0))


def feed(e: EkfStandIn, t: float, pos: tuple[float, float, float], **kw: object) -> bool:
    args: dict[str, object] = {"q_wxyz": Q, "frame_id": 1, "reset_counter": 0, **kw}
    return e.on_vision(t, t, pos_ned_m=pos, **args)  # type: ignore[arg-type]


def test_unnormalised_quaternion_dropped() -> None:
    e = EkfStandIn()
    assert not feed(e, 0.0, (0, 0, 0), q_wxyz=(1.0, 0.0, 0.0, 1e-2))
    assert feed(e, 0.02, (0, 0, 0), q_wxyz=(1.0 + 5e-6, 0.0, 0.0, 0.0))
    assert e.drops["bad_quaternion"] == 1


def test_samples_closer_than_10ms_dropped() -> None:
    e = EkfStandIn()
    assert feed(e, 0.000, (0, 0, 0))
    assert not feed(e, 0.009, (0, 0, 0))
    assert feed(e, 0.010, (0, 0, 0))
    assert e.drops["too_fast"] == 1
    assert e.fused_count == 2


def test_mocap_estimator_type_ignored() -> None:
    e = EkfStandIn()
    assert not feed(e, 0.0, (0, 0, 0), estimator_type=MAV_ESTIMATOR_TYPE_MOCAP)
    assert not e.navigating


def test_fusion_times_out_after_400ms_then_dead_reckons_until_noaid_timeout() -> None:
    e = EkfStandIn(noaid_timeout_s=5.0)
    feed(e, 0.0, (0, 0, -1))
    e.step(0.40, *STILL)
    assert e.fusing
    assert e.navigating
    e.step(0.41, *STILL)
    assert not e.fusing  # PX4: "EV data stopped" after 400 ms
    assert e.navigating  # ...but the local position stays valid while EKF2 dead-reckons (EKF2_NOAID_TOUT)
    e.step(5.0, *STILL)
    assert e.navigating
    e.step(5.01, *STILL)
    assert not e.navigating


def test_reset_counter_change_jumps_otherwise_filters() -> None:
    e = EkfStandIn(fusion_gain=0.5)
    feed(e, 0.0, (0.0, 0.0, -1.0))
    feed(e, 0.02, (1.0, 0.0, -1.0))
    assert e.pos_ned_m[0] == pytest.approx(0.5)  # filtered, not jumped
    feed(e, 0.04, (5.0, 0.0, -1.0), reset_counter=1)
    assert e.pos_ned_m[0] == pytest.approx(5.0)  # reset: jumps to the new pose
    assert e.counters.resets == 1


def test_estimate_propagates_with_true_velocity() -> None:
    e = EkfStandIn()
    feed(e, 0.0, (0.0, 0.0, -1.0))
    e.step(0.1, (2.0, 0.0, 0.0), Q, (0.0, 0.0, 0.0))
    assert e.pos_ned_m[0] == pytest.approx(0.2)


def test_local_frd_fuses_but_heading_not_ok() -> None:
    e = EkfStandIn()
    assert feed(e, 0.0, (0, 0, 0), frame_id=20)
    assert e.navigating
    assert not e.heading_ok
    assert feed(e, 0.02, (0, 0, 0), frame_id=1)
    assert e.heading_ok


def test_origin_before_fusion_shifts_z_after_does_not_and_reset_loses_it() -> None:
    before = EkfStandIn()
    before.set_origin(42.0, -71.0, 25.0)
    feed(before, 0.0, (0.0, 0.0, -1.0))
    assert before.pos_ned_m[2] == pytest.approx(24.0)
    after = EkfStandIn()
    feed(after, 0.0, (0.0, 0.0, -1.0))
    after.set_origin(42.0, -71.0, 25.0)
    assert after.pos_ned_m[2] == pytest.approx(-1.0)
    assert after.origin_set
    after.reset()
    assert not after.origin_set
    assert after.origin_lla is None


def test_params_text_parse_errors_name_the_line() -> None:
    good = parse_params_text("# c\n1\t1\tEKF2_HGT_REF\t3\t6\n1\t1\tEKF2_EV_DELAY\t10.5\t9\n", "x.params")
    assert [(p.name, p.value, p.type_id) for p in good] == [("EKF2_HGT_REF", 3.0, 6), ("EKF2_EV_DELAY", 10.5, 9)]
    with pytest.raises(ParamFileError, match=r"x.params:2"):
        parse_params_text("1\t1\tA\t1\t6\n1\t1\tB\tfoo\t6\n", "x.params")
    with pytest.raises(ParamFileError, match="duplicate"):
        parse_params_text("1\t1\tA\t1\t6\n1\t1\tA\t2\t6\n", "x.params")


def test_param_store_set_rounds_ints_and_refuses_unknown() -> None:
    s = ParamStore(parse_params_text("1\t1\tRC_MAP_KILL_SW\t5\t6\n"))
    e = s.set("RC_MAP_KILL_SW", 6.4)
    assert e is not None
    assert e.value == 6.0
    assert s.set("NOPE", 1.0) is None
    assert decode_bytewise(encode_bytewise(e), 6) == 6.0
