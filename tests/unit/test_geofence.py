"""The room geofence: inside, outside (warn, refuse transitions), far outside (kill or warn)."""

from __future__ import annotations

import pytest

from spero_onboard.app.geofence import check_geofence
from spero_onboard.config.schema import GeofenceConfig

pytestmark = pytest.mark.unit

CFG = GeofenceConfig(min_ned_m=(-4.0, -3.0, -3.0), max_ned_m=(4.0, 3.0, 0.5), kill_margin_m=1.0)


def test_inside() -> None:
    st = check_geofence((3.9, -2.9, -2.9), CFG)
    assert st.inside
    assert not st.kill
    assert st.outside_by_m == 0.0


@pytest.mark.parametrize(
    ("pos", "axis", "by"),
    [((4.5, 0.0, -1.0), "N", 0.5), ((0.0, -3.2, -1.0), "E", 0.2), ((0.0, 0.0, -3.7), "D", 0.7)],
)
def test_outside_names_axis_and_distance_without_kill(pos: tuple[float, float, float], axis: str, by: float) -> None:
    st = check_geofence(pos, CFG)
    assert not st.inside
    assert not st.far_outside
    assert not st.kill
    assert st.outside_by_m == pytest.approx(by)
    assert f"on {axis}" in st.reason


def test_far_outside_is_a_kill_by_default_and_a_warning_when_configured() -> None:
    st = check_geofence((0.0, 0.0, -4.01), CFG)
    assert st.far_outside
    assert st.kill
    assert "kill" in st.reason
    warn = GeofenceConfig(min_ned_m=CFG.min_ned_m, max_ned_m=CFG.max_ned_m, far_outside_action="warn")
    st = check_geofence((0.0, 0.0, -4.01), warn)
    assert st.far_outside
    assert not st.kill
    assert not st.inside


def test_margin_boundary() -> None:
    assert not check_geofence((5.0, 0.0, 0.0), CFG).far_outside  # exactly 1.0 m out: not beyond the margin
    assert check_geofence((5.01, 0.0, 0.0), CFG).far_outside


def test_no_pose_and_disabled() -> None:
    st = check_geofence(None, CFG)
    assert st.inside
    assert not st.known
    st = check_geofence((100.0, 0.0, 0.0), GeofenceConfig(enabled=False))
    assert st.inside
    assert not st.kill
