"""Outside tools see emulated FC2 as a PX4 VTOL: pymavlink (mavutil) and MAVSDK-Python connect to the
real-time runner over loopback UDP. These run on the wall clock by nature; every wait has a strict timeout."""

from __future__ import annotations

import asyncio
import os
import threading
from collections.abc import Iterator

import pytest

from sim.px4.realtime import RealtimeSim
from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration


@pytest.fixture
def realtime() -> Iterator[RealtimeSim]:
    sim = RealtimeSim(free_udp_port(), free_udp_port(), plant="quad")
    stop = threading.Event()
    th = threading.Thread(target=sim.run, kwargs={"stop": stop}, daemon=True)
    th.start()
    yield sim
    stop.set()
    th.join(timeout=5)
    sim.close()


def test_pymavlink_sees_px4_vtol_heartbeat_attitude_position(realtime: RealtimeSim) -> None:
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{realtime.fc2.port}", source_system=255, source_component=190, dialect="common"
    )
    try:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # a GCS speaks first; the board answers the last sender
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        assert hb.type == 22  # MAV_TYPE_VTOL_FIXEDROTOR: PX4's standard VTOL
        assert hb.get_srcSystem() == 2
        att = conn.recv_match(type="ATTITUDE", blocking=True, timeout=5)
        pos = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=5)
        assert att is not None
        assert pos is not None
        assert abs(pos.z) < 0.1  # the quad plant rests on the floor at z = 0
    finally:
        conn.close()


def test_mavsdk_sees_px4_autopilot_attitude_and_position(realtime: RealtimeSim) -> None:
    mavsdk = pytest.importorskip("mavsdk")
    try:
        from mavsdk.asyncio import Mavsdk
    except ImportError as exc:  # pragma: no cover - depends on the installed wheel
        pytest.skip(f"mavsdk wheel without its native asyncio binding: {exc}")

    async def scenario() -> tuple[bool, str, float, float]:
        config = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        async with Mavsdk(config) as m:
            await m.add_any_connection(f"udpout://127.0.0.1:{realtime.fc2.port}")
            system = await m.first_autopilot(timeout_s=10.0)
            assert system is not None, "MAVSDK found no autopilot"
            has_ap = await system.has_autopilot()
            autopilot = (await system.autopilot_type()).name
            from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

            tel = TelemetryAsync(system)
            euler_gen = tel.subscribe_attitude_euler()
            pv_gen = tel.subscribe_position_velocity_ned()
            try:
                euler = await asyncio.wait_for(euler_gen.__anext__(), 10.0)
                pv = await asyncio.wait_for(pv_gen.__anext__(), 10.0)
            finally:
                await euler_gen.aclose()
                await pv_gen.aclose()
            return has_ap, autopilot, float(euler.roll_deg), float(pv.position.down_m)

    has_ap, autopilot, roll_deg, down = asyncio.run(asyncio.wait_for(scenario(), 30.0))
    assert has_ap
    assert autopilot == "PX4"
    assert abs(roll_deg) < 1.0  # resting level
    assert abs(down) < 0.1
