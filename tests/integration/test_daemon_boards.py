"""``spero-onboard run`` in lockstep against the sim's emulated PX4 boards, plant and Vicon emulator, all
over loopback: the daemon feeds both EKFs from Vicon, sends the global origin only once they navigate
(so local z stays on the mocap), heartbeats its state to both boards, and its preflight names a wrong
essential EKF2 parameter read from a board over its own link."""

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
from tests.conftest import free_udp_port
from tests.integration.test_daemon import start, stop

pytestmark = pytest.mark.integration

DT_S = 0.01
RC_US = [1500, 1500, 1000, 1500, 1000, 1000, 1000, 1000]


def _answered(sock: socket.socket, want: bytes) -> bool:
    """True once ``want`` arrives; False on a timeout (an answer to an earlier, retried request is skipped)."""
    while True:
        try:
            data, _ = sock.recvfrom(64)
        except TimeoutError:
            return False
        if data == want:
            return True


def test_daemon_feeds_both_ekfs_sends_origin_after_fusion_and_checks_params(tmp_path: Path) -> None:
    fc1 = Fc1Board(port=0, params=ParamStore(load_params_file(default_params_path("fc1"))))
    fc2 = Fc2Board(
        port=0,
        params=ParamStore(load_params_file(default_params_path("fc2")), overrides={"EKF2_GPS_CTRL": 1.0}),
    )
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
    fused_before_origin: list[bool] = []
    try:
        deadline = time.monotonic() + 60.0
        while ticks < 400 and time.monotonic() < deadline:
            t_s = 1.0 + ticks * DT_S
            truth = plant.truth()
            for d in vicon.frame(t_s, truth):
                sim.sendto(d, ("127.0.0.1", vicon_port))
            # the frame arrives at t_s: the arrival mark, answered once the daemon relayed it (lockstep protocol)
            body = struct.pack("<QI", round(t_s * 1e9), seq)
            sim.sendto(b"SPAT" + body, ("127.0.0.1", tick_port))
            if not _answered(sim, b"SPAK" + body):
                continue  # the daemon is still starting: send it all again
            for b in (fc1, fc2):
                b.step(t_s, truth)
            sim.sendto(b"SPTK" + body, ("127.0.0.1", tick_port))
            if not _answered(sim, b"SPDN" + body):
                continue  # the daemon is still starting: send the tick again
            seq += 1
            for b in (fc1, fc2):
                b.receive(t_s)
                if b.ekf.origin_set and len(fused_before_origin) < b.system_id:
                    fused_before_origin.append(b.ekf.fused_count > 0)
            plant.step(merge_inputs(fc1.outputs(), fc2.outputs(), 0.0), DT_S)
            ticks += 1
        assert ticks == 400, "lockstep ticks answered"
        for b in (fc1, fc2):
            assert b.ekf.navigating, f"FC{b.system_id} EKF fuses the relayed Vicon poses"
            assert b.ekf.origin_set, f"FC{b.system_id} got SET_GPS_GLOBAL_ORIGIN"
            assert b.companion_custom_mode == 0  # the daemon's heartbeat: DISARMED
            assert b.companion_heartbeats >= 3
        assert fused_before_origin == [True, True]  # never before fusion started
        assert any("ARMING REFUSED" in t for t in fc2.statustexts), fc2.statustexts[-10:]
        assert any("EKF2_GPS_CTRL" in t for t in fc2.statustexts)
        assert any("FC1: all" in t and "parameters match" in t for t in fc1.statustexts)
        assert not any("FC1 params: ARMING REFUSED" in t for t in fc1.statustexts + fc2.statustexts), fc1.statustexts
    finally:
        sim.close()
        code, err = stop(proc)
        fc1.close()
        fc2.close()
    assert code == 0, err
