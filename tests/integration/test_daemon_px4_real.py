"""The daemon against the emulated boards as PX4 really behaves (issue 17), in lockstep over loopback: FC2 put
into FW on the ground (PX4 accepts that and switches at once) is an event and is commanded back to MC
within a tick; the logs say when each EKF navigates and when the origin went out, with the figures that
decided them; and the daemon takes the lock that keeps ``px4 check`` off its links."""

from __future__ import annotations

import socket
import struct
import time
from pathlib import Path

import pytest

from sim.plant import Plant
from sim.px4.fc1 import Fc1Board
from sim.px4.fc2 import Fc2Board
from sim.px4.inputs import merge_inputs
from sim.px4.params import ParamStore, default_params_path, load_params_file
from sim.vicon import ViconEmulator, ViconEmulatorConfig
from spero_onboard.app.state_file import DaemonLock
from spero_onboard.core.states import VtolMode
from tests.conftest import free_udp_port
from tests.integration.test_daemon import start, stop

pytestmark = pytest.mark.integration

DT_S = 0.01
RC_US = [1500, 1500, 1000, 1500, 1000, 1000, 1000, 1000]


def test_fc2_in_fw_on_the_ground_is_an_event_and_commanded_back_and_origin_events(tmp_path: Path) -> None:
    fc1 = Fc1Board(port=0, params=ParamStore(load_params_file(default_params_path("fc1"))))
    fc2 = Fc2Board(port=0, params=ParamStore(load_params_file(default_params_path("fc2"))))
    fc2._on_vtol_request(int(VtolMode.FW), 0.0)  # another tool put FC2 in FW on the ground: PX4 switches at once
    assert fc2.vtol_state == VtolMode.FW
    for b in (fc1, fc2):
        b.set_rc(RC_US)
    plant = Plant()
    vicon = ViconEmulator(ViconEmulatorConfig(body_name="SPERO"), seed=3)
    vicon_port, tick_port = free_udp_port(), free_udp_port()
    cfg = tmp_path / "boards.toml"
    cfg.write_text(
        f"""
[mocap]
body = "SPERO"
listen = "127.0.0.1:{vicon_port}"
rotor_body = ""
wing_body = ""
origin_lla = [42.3601, -71.0942, 10.0]
[fc1]
url = "udpout:127.0.0.1:{fc1.port}"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:{fc2.port}"
system_id = 2
[px4]
origin_track_hold_s = 0.5
[daemon]
state_file = "{tmp_path}/state.json"
settle_s = 0.3
[sim]
lockstep = "127.0.0.1:{tick_port}"
"""
    )
    proc = start(cfg)
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sim.bind(("127.0.0.1", 0))
    sim.settimeout(0.05)
    ticks = 0
    seq = 0
    mc_at: float | None = None
    held_lock: int | None = None
    try:
        deadline = time.monotonic() + 60.0
        while ticks < 300 and time.monotonic() < deadline:
            t_s = 1.0 + ticks * DT_S
            truth = plant.truth()
            for d in vicon.frame(t_s, truth):
                sim.sendto(d, ("127.0.0.1", vicon_port))
            # the arrival mark: the daemon relays the frame now (docs/ARCHITECTURE.md "Lockstep")
            sim.sendto(b"SPAT" + struct.pack("<QI", round(t_s * 1e9), seq), ("127.0.0.1", tick_port))
            try:
                while sim.recvfrom(64)[0][:4] != b"SPAK":
                    pass
            except TimeoutError:
                continue
            for b in (fc1, fc2):
                b.step(t_s, truth)
            sim.sendto(b"SPTK" + struct.pack("<QI", round(t_s * 1e9), seq), ("127.0.0.1", tick_port))
            try:
                data, _ = sim.recvfrom(64)
                assert data == b"SPDN" + struct.pack("<QI", round(t_s * 1e9), seq)
            except TimeoutError:
                continue
            seq += 1
            for b in (fc1, fc2):
                b.receive(t_s)
            if mc_at is None and fc2.vtol_state == VtolMode.MC:
                mc_at = t_s
            plant.step(merge_inputs(fc1.outputs(), fc2.outputs(), 0.0), DT_S)
            ticks += 1
        held_lock = DaemonLock(f"{tmp_path}/state.json").holder()
        assert ticks == 300
    finally:
        sim.close()
        code, err = stop(proc)
        fc1.close()
        fc2.close()
    assert code == 0, err
    assert mc_at is not None, "the daemon commanded FC2 back to MC"
    assert "fc2 reports VTOL FW but DISARMED requires MC: commanding MC" in err
    assert "fc2 VTOL MC: agrees with DISARMED again" in err
    for name in ("fc1", "fc2"):
        assert f"{name} EKF navigating on the mocap: LOCAL_POSITION_NED within" in err
        assert f"{name} SET_GPS_GLOBAL_ORIGIN sent (send 1): lat 42.3601000 lon -71.0942000 alt 10.000 m" in err
    assert held_lock == proc.pid  # the running daemon held the lock px4 check looks for
