"""``spero-onboard run`` in lockstep against the sim's emulated boards, with a forger on loopback streaming
RC_CHANNELS "kill off" as FC2 (system 2, component 1) to the daemon's FC2 link while the real FC2 reports
the kill switch on (issue 14's row "RC_CHANNELS on UDP links"): the daemon enters KILL on the first tick
after it has settled, and the forged frames are counted as foreign, never read."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import socket
import struct
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common

from sim.plant import Plant
from sim.px4.fc1 import Fc1Board
from sim.px4.fc2 import Fc2Board
from sim.px4.params import ParamStore, default_params_path, load_params_file
from tests.conftest import free_udp_port
from tests.integration.test_daemon import start, stop

pytestmark = pytest.mark.integration

DT_S = 0.01
KILL_ON = [1500, 1500, 1000, 1500, 2000, 1000, 1000, 1000]  # channel 5 = RC_MAP_KILL_SW on both boards
FORGED_KILL_OFF = [1500, 1500, 1000, 1500, 1000, 1000, 1000, 1000]
KILL = 10  # the companion heartbeat's custom_mode for KILL


def _forged_rc(mav: common.MAVLink) -> bytes:
    chans = [*FORGED_KILL_OFF, *([65535] * 10)]
    return bytes(mav.rc_channels_encode(1000, 18, *chans, 200).pack(mav))


def test_forged_kill_off_stream_does_not_keep_the_daemon_out_of_kill(tmp_path: Path) -> None:
    fc1 = Fc1Board(port=0, params=ParamStore(load_params_file(default_params_path("fc1"))))
    fc2 = Fc2Board(port=0, params=ParamStore(load_params_file(default_params_path("fc2"))))
    for b in (fc1, fc2):
        b.set_rc(KILL_ON)
    plant = Plant()
    tick_port = free_udp_port()
    cfg = tmp_path / "trust.toml"
    cfg.write_text(
        f"""
[mocap]
body = "SPERO"
listen = "127.0.0.1:{free_udp_port()}"
rotor_body = ""
wing_body = ""
[fc1]
url = "udpout:127.0.0.1:{fc1.port}"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:{fc2.port}"
system_id = 2
[daemon]
state_file = "{tmp_path}/state.json"
log_dir = "{tmp_path}/logs"
settle_s = 0.3
[sim]
lockstep = "127.0.0.1:{tick_port}"
"""
    )
    proc = start(cfg)
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sim.bind(("127.0.0.1", 0))
    sim.settimeout(0.05)
    forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    forger.bind(("127.0.0.1", 0))
    forged = common.MAVLink(None, srcSystem=2, srcComponent=1)
    ticks = seq = forged_sent = 0
    modes: list[int | None] = []
    try:
        deadline = time.monotonic() + 60.0
        while ticks < 150 and time.monotonic() < deadline:
            t_s = 1.0 + ticks * DT_S
            truth = plant.truth()
            for b in (fc1, fc2):
                b.step(t_s, truth)
            daemon_fc2 = fc2._remote  # the daemon's FC2 link address, once it has spoken to the board
            if daemon_fc2 is not None and daemon_fc2[1] != fc2.port:
                for _ in range(3):  # after the board's frames: the forger always speaks last
                    forger.sendto(_forged_rc(forged), daemon_fc2)
                    forged_sent += 1
            sim.sendto(b"SPTK" + struct.pack("<QI", round(t_s * 1e9), seq), ("127.0.0.1", tick_port))
            try:
                data, _ = sim.recvfrom(64)
            except TimeoutError:
                continue  # still starting: the same tick again
            assert data == b"SPDN" + struct.pack("<QI", round(t_s * 1e9), seq)
            seq += 1
            for b in (fc1, fc2):
                b.receive(t_s)
            modes.append(fc2.companion_custom_mode)
            ticks += 1
        assert ticks == 150
        assert forged_sent > 300
        settled = modes.index(KILL) if KILL in modes else None
        assert settled is not None, f"never in KILL: companion modes {sorted(set(modes), key=str)}"
        assert settled * DT_S < 0.3 + 0.3, "KILL on the first ticks after the settle"
        assert all(m == KILL for m in modes[settled:]), "held in KILL while the forger streams kill off"
    finally:
        sim.close()
        forger.close()
        code, err = stop(proc)
        fc1.close()
        fc2.close()
    assert code == 0, err
