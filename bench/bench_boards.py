"""Cost of the emulated boards in lockstep: receive() + step() per board per 10 ms tick, with the daemon's
traffic (FC1: ODOMETRY 50 Hz, DO_SET_ACTUATOR 100 Hz, heartbeat 1 Hz, TIMESYNC replies, RAW_RPM asked at
50 Hz; FC2: ODOMETRY 50 Hz, heartbeat, TIMESYNC replies, RC at 50 Hz from the pilot), both boards armed.
The daemon side (sending, draining) is not timed. Run: ``.venv/bin/python bench/bench_boards.py``."""

from __future__ import annotations

import argparse
import math
import os
import platform
import socket
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sim.px4.common import Px4Board
from sim.px4.fc1 import Fc1Board
from sim.px4.fc2 import Fc2Board
from sim.px4.params import ParamStore, default_params_path, load_params_file
from sim.px4.quad_plant import static_truth

NAN = math.nan


class Daemon:
    def __init__(self, board: Px4Board) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", board.port)
        self.mav = mavlink.MAVLink(None, srcSystem=board.system_id, srcComponent=191)
        self.target = board.system_id

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def drain(self) -> list[mavlink.MAVLink_message]:
        out: list[mavlink.MAVLink_message] = []
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return out
            out.extend(self.mav.parse_buffer(data) or [])


def run(seconds: float, clock: str = "wall") -> dict[str, float]:
    now = time.process_time if clock == "cpu" else time.perf_counter
    fc1 = Fc1Board(port=0, params=ParamStore(load_params_file(default_params_path("fc1"))))
    # COM_DISARM_PRFLT -1: the bench never takes off, and PX4 would auto-disarm after 10 s
    fc2 = Fc2Board(port=0, params=ParamStore(load_params_file(default_params_path("fc2")), {"COM_DISARM_PRFLT": -1}))
    d1, d2 = Daemon(fc1), Daemon(fc2)
    rc = [1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000]
    cost = {"fc1": 0.0, "fc2": 0.0}
    n = round(seconds * 100)
    truth_ground = static_truth(0.0, (0.0, 0.0, -0.8), rotor_speed_rad_s=80.0, cb_speeds_rad_s=(300.0, 300.0))
    nan21 = [NAN] * 21
    for d in (d1, d2):
        d.send(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        d.send(mavlink.MAVLink_set_gps_global_origin_message(d.target, 423601000, -710942000, 10000))
    armed = False
    for i in range(n):
        t = i * 0.01
        for d in (d1, d2):
            if i % 2 == 0:
                d.send(
                    mavlink.MAVLink_odometry_message(
                        round(t * 1e6), 1, 12, 0.0, 0.0, -0.8, [1.0, 0.0, 0.0, 0.0], NAN, NAN, NAN, NAN, NAN, NAN,
                        nan21, nan21, 0, 2, 100,
                    )
                )  # fmt: skip
            if i % 100 == 0:
                d.send(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        d1.send(mavlink.MAVLink_command_long_message(1, 1, 187, 0, 0.5, 0.2, 0.2, 0.0, 0.0, -1.0, 0.0))
        if i == 30:
            d1.send(mavlink.MAVLink_command_long_message(1, 1, 511, 0, 339, 20000, 0, 0, 0, 0, 0))
            for d in (d1, d2):
                d.send(mavlink.MAVLink_command_long_message(d.target, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
            armed = True
        if i % 2 == 0:
            fc1.set_rc(rc)
            fc2.set_rc(rc)
        for name, b in (("fc1", fc1), ("fc2", fc2)):
            t0 = now()
            b.receive(t)
            b.step(t, truth_ground)
            cost[name] += now() - t0
        for d in (d1, d2):  # the daemon answers TIMESYNC in the same tick
            for m in d.drain():
                if m.get_type() == "TIMESYNC" and m.tc1 == 0:
                    d.send(mavlink.MAVLink_timesync_message(m.ts1 + 1, m.ts1))
    if not (armed and fc1.armed and fc2.armed):
        raise RuntimeError(f"bench setup failed to arm: {fc1.sent_statustexts} {fc2.sent_statustexts}")
    fc1.close()
    fc2.close()
    return {k: v / n * 1e6 for k, v in cost.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="cpu: this process's CPU time (a loaded machine inflates it far less than the wall clock)",
    )
    args = ap.parse_args()
    best: dict[str, float] = {}
    for _ in range(args.repeats):
        r = run(args.seconds, args.clock)
        for k, v in r.items():
            best[k] = min(best.get(k, math.inf), v)
    cpu = platform.processor() or platform.machine()
    print(f"machine: nproc {os.cpu_count()}, {cpu}, Python {platform.python_version()}")
    for k, v in best.items():
        what = f"receive + step, {args.clock} clock"
        print(f"{k}: {v:.1f} us per tick ({what}), best of {args.repeats} x {args.seconds:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
