"""MocapConfig.validate and the probe's loop/printing with a fake source and a manual clock."""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from dataclasses import replace

import pytest

from spero_onboard.core.clock import ManualClock
from spero_onboard.frames.rotations import euler_to_quat
from spero_onboard.mocap.cli_probe import probe_loop
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.types import MocapSample
from spero_onboard.relay import MocapRelay

pytestmark = pytest.mark.unit

OK = MocapConfig(body="SPERO")


def test_defaults_are_valid() -> None:
    assert OK.validate() == []


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"body": ""}, "mocap.body: required"),
        ({"rate_hz": 150.0}, "mocap.rate_hz: 150 is above 100; PX4 drops EV samples closer than 10 ms"),
        ({"source": "optitrack"}, "mocap.source"),
        ({"listen": "51001"}, "mocap.listen"),
        ({"world": "ned"}, "mocap.world"),
        ({"euler": "XXY"}, "mocap.euler"),
        ({"euler": "XyZ"}, "mocap.euler"),
        ({"origin_lla": (95.0, 0.0, 0.0)}, "mocap.origin_lla"),
        ({"timeout_s": 0.5}, "mocap.timeout_s"),
        ({"reacquire_samples": 0}, "mocap.reacquire_samples"),
        ({"frozen_frames": 1}, "mocap.frozen_frames"),
        ({"covariance_pos_m2": -1.0}, "mocap.covariance_pos_m2"),
        ({"rotor_body": "SPERO"}, "mocap.rotor_body"),
        ({"natnet_up_axis": "x"}, "mocap.natnet_up_axis"),
        ({"zenoh_connect": ("127.0.0.1:7447",)}, "mocap.zenoh_connect"),
        ({"body": "A" * 24}, "23 bytes"),
    ],
)
def test_each_problem_names_its_key(change: dict[str, object], key: str) -> None:
    problems = replace(OK, **change).validate()  # type: ignore[arg-type]
    assert any(key in p for p in problems), problems


def test_extrinsic_and_other_conventions_are_valid() -> None:
    for conv in ("xyz", "ZYX", "zyx", "XYX"):
        assert replace(OK, euler=conv).validate() == []


class FakeSource:
    """Frames at 100 Hz of the clock; yawed 90 deg left in the room."""

    def __init__(self, clock: ManualClock) -> None:
        self.clock = clock
        self.k = 0

    def fileno(self) -> int | None:
        return None

    def poll(self, now_ns: int) -> list[MocapSample]:
        self.k += 1
        q = euler_to_quat((0.0, 0.0, math.pi / 2), "XYZ")
        return [MocapSample("vicon", "SPERO", self.k, now_ns, (1.0 + 1e-7 * self.k, 2.0, 0.5), q)]

    def close(self) -> None:
        pass

    def counters(self) -> Mapping[str, int]:
        return {}


def test_probe_prints_ned_pose_and_signs() -> None:
    clock = ManualClock()
    out = io.StringIO()
    lines = probe_loop(
        OK,
        FakeSource(clock),
        MocapRelay(OK),
        clock.monotonic_ns,
        clock.advance_s,
        out=out,
        count=12,
        interval_s=0.1,
    )
    text = out.getvalue()
    assert lines == 12
    assert "SPERO: N  +1.000 E  -2.000 D  -0.500 m" in text
    assert "yaw   -90.0 deg" in text  # a left turn in the room is a negative NED yaw
    assert "healthy, 100 Hz accepted, reset_counter 0; rejected: none" in text.splitlines()[-1]
