"""Helpers for the emulated-board tests (no tests here): a raw pymavlink "daemon" on a loopback UDP socket
and a lockstep rig that ticks one board at 100 Hz."""

from __future__ import annotations

import math
import os
import socket
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sim.interfaces import PlantTruth
from sim.px4.common import Px4Board
from sim.px4.fc1 import Fc1Board
from sim.px4.fc2 import Fc2Board
from sim.px4.params import ParamStore, default_params_path, load_params_file
from sim.px4.quad_plant import static_truth

ORIGIN = (42.3601, -71.0942, 10.0)


def store(board: str, **overrides: float) -> ParamStore:
    return ParamStore(load_params_file(default_params_path(board)), overrides)


class Gcs:
    """The daemon's side of one link: sends as (sysid, 191), collects everything the board says."""

    def __init__(self, board_port: int, sysid: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", board_port)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=191)
        self.target = sysid
        self.msgs: list[Any] = []
        self.datagrams = 0

    def close(self) -> None:
        self.sock.close()

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))

    def command(self, cmd: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.send(mavlink.MAVLink_command_long_message(self.target, 1, cmd, 0, *p))

    def odometry(
        self,
        pos: tuple[float, float, float],
        *,
        q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
        frame: int = 1,
        estimator: int = 2,
        reset_counter: int = 0,
        time_usec: int = 0,
        quality: int = 100,
    ) -> None:
        nan = math.nan
        self.send(
            mavlink.MAVLink_odometry_message(
                time_usec, frame, 12, pos[0], pos[1], pos[2], list(q), nan, nan, nan, nan, nan, nan,
                [nan] * 21, [nan] * 21, reset_counter, estimator, quality,
            )
        )  # fmt: skip

    def origin(self, lla: tuple[float, float, float] = ORIGIN) -> None:
        self.send(
            mavlink.MAVLink_set_gps_global_origin_message(
                self.target, round(lla[0] * 1e7), round(lla[1] * 1e7), round(lla[2] * 1000)
            )
        )

    def poll(self) -> list[Any]:
        new: list[Any] = []
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                break
            self.datagrams += 1
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    new.append(m)
        self.msgs.extend(new)
        return new

    def of(self, name: str) -> list[Any]:
        return [m for m in self.msgs if m.get_type() == name]

    def acks(self, cmd: int) -> list[int]:
        return [m.result for m in self.of("COMMAND_ACK") if m.command == cmd]

    def texts(self) -> list[str]:
        return [m.text for m in self.of("STATUSTEXT")]


class Rig:
    """One board in lockstep with a Gcs at 100 Hz: ``tick`` = receive, step, then the Gcs reads."""

    def __init__(self, board: Px4Board, truth: PlantTruth | None = None) -> None:
        self.board = board
        self.gcs = Gcs(board.port, board.system_id)
        self.t = 0.0
        self.truth_fn: Callable[[float], PlantTruth] = static_truth if truth is None else (lambda t: truth)
        self.vision = False
        self.vision_pos = (0.0, 0.0, -1.0)
        self.vision_follows_truth = False  # True: the vision is the truth's position (a moving vehicle)
        self.reset_counter = 0  # the ODOMETRY's reset_counter: raise it to say the pose may jump
        self.gcs.heartbeat()
        self.tick()

    def close(self) -> None:
        self.gcs.close()
        self.board.close()

    def tick(self, n: int = 1, dt: float = 0.01) -> None:
        for _ in range(n):
            truth = self.truth_fn(self.t)
            if self.vision_follows_truth:
                self.vision_pos = truth.pos_ned_m
            if self.vision and round(self.t / dt) % 2 == 0:  # 50 Hz vision like the relay
                self.gcs.odometry(self.vision_pos, reset_counter=self.reset_counter)
            self.board.receive(self.t)
            self.board.step(self.t, truth)
            self.gcs.poll()
            self.t = round(self.t + dt, 9)

    def navigate(self, with_origin: bool = True) -> None:
        """Vision on until the EKF navigates: EKF2 fuses on a horizon 190 ms behind and starts on the second
        sample, so about 0.25 s after the first one (sim/px4/ekf.py)."""
        self.vision = True
        self.tick(30)
        if with_origin:
            self.gcs.origin()
            self.tick(2)


class Kinematic:
    """A truth that moves as told: its position integrates ``vel`` (NED, set it any time; a step in velocity is
    a kick the IMU feels), with ``airspeed_m_s`` as given, never below the floor (z = 0). The boards' IMU and EKF
    then see a consistent vehicle, where a teleported ``static_truth`` would be invisible to the IMU and
    rejected by EKF2's innovation gate."""

    def __init__(self, pos_ned_m: tuple[float, float, float] = (0.0, 0.0, -1.0)) -> None:
        self.pos = list(pos_ned_m)
        self.vel = (0.0, 0.0, 0.0)
        self.airspeed_m_s = 0.0
        self._t: float | None = None
        self._last_vel = self.vel

    def __call__(self, t: float) -> PlantTruth:
        if self._t is not None:
            h = t - self._t
            for i in range(3):  # a velocity step is a constant acceleration over the step: what the IMU integrates
                self.pos[i] += 0.5 * (self._last_vel[i] + self.vel[i]) * h
        self._t = t
        landed = self.pos[2] >= 0.0
        if landed:
            self.pos[2] = 0.0
            self.vel = (self.vel[0], self.vel[1], min(0.0, self.vel[2]))
        self._last_vel = self.vel
        return static_truth(
            t,
            (self.pos[0], self.pos[1], self.pos[2]),
            landed=landed,
            airspeed_m_s=self.airspeed_m_s,
            vel_ned_m_s=self.vel,
        )


def fc1_rig(**overrides: float) -> Rig:
    return Rig(Fc1Board(port=0, params=store("fc1", **overrides)))


def fc2_rig(**overrides: float) -> Rig:
    return Rig(Fc2Board(port=0, params=store("fc2", **overrides)))


RC_IDLE = [1500, 1500, 1000, 1500, 1000, 1000, 1000, 1000]  # kill (ch5) off
