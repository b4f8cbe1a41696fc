"""The lockstep runner's ordering contract (sim/world.py ``World._loop``), on real loopback sockets.

The daemon here is a stand-in written into the test (``_wait_done`` does its part synchronously), because
the contract is about what the runner puts on the wire and when; the real daemon's side is covered by
tests/sim. What must hold, in both command-delay modes:

- the Vicon frame of t (ideal link: it arrives at its capture time) is in the daemon's Vicon socket when the
  arrival mark SPAT(t) goes out, and nothing of t + dt; the mark comes before SPTK(t);
- the boards collect what the daemon sent in tick k right after SPDN(k), so frames of tick k + 1 never mix in;
- a command sent in tick k acts on the plant's step from t_k + dt (delay 1, pipelined) or from t_k (delay 0).
"""

from __future__ import annotations

import dataclasses
import os
import socket
import struct
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sim.scenarios import SCENARIOS
from sim.world import World
from spero_onboard.mocap.vicon import decode_datagram

pytestmark = pytest.mark.integration

CMD_TICK = 5  # the stand-in daemon sends one HEARTBEAT to FC1 in this tick
N_TICKS = 12


class _NoProcess:
    """Stands in for DaemonProcess: nothing to start, always alive."""

    starts = 1
    stopped = False  # the sim never stops it (DaemonProcess.stopped)
    cpu: int | None = None
    pid: int | None = None

    def exit_status(self) -> int | None:
        return None

    def start(self) -> None:
        pass

    def alive(self) -> bool:
        return True

    def stop(self) -> int | None:
        return 0


class StandInWorld(World):
    """World with the daemon replaced by ``_wait_done``: it reads SPTK and the Vicon socket, sends its
    frames to the boards, and answers at once."""

    def setup_stand_in(self) -> None:
        self.daemon = _NoProcess()  # type: ignore[assignment]
        self.lock_rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.lock_rx.bind(self.tick_addr)
        self.lock_rx.setblocking(False)
        self.vicon_rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vicon_rx.bind(self.vicon_addr)
        self.vicon_rx.setblocking(False)
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.tx.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
        self.frames_at_tick: dict[int, set[int]] = {}  # by SPAT(t): k = round(t / dt)
        self.wire: list[tuple[bytes, int]] = []  # lockstep datagrams in the order they came: (magic, t_ns)
        self.rx_at_advance: list[tuple[float, int]] = []  # (t the plant steps to, FC1 messages handled)

    def _wait_answer(self, magic: bytes, seq: int, timeout_s: float) -> bool:
        if magic == b"SPDN":
            return self._wait_done(seq, timeout_s)
        data = self.lock_rx.recv(64)
        assert data[:4] == b"SPAT"
        t_ns, got = struct.unpack_from("<QI", data, 4)
        assert got == seq
        self.wire.append((data[:4], t_ns))
        frames: set[int] = set()
        while True:
            try:
                frames.add(decode_datagram(self.vicon_rx.recv(2048)).frame_number)
            except BlockingIOError:
                break
        self.frames_at_tick[round(t_ns / 10_000_000)] = frames
        return True

    def _wait_done(self, seq: int, timeout_s: float) -> bool:
        data = self.lock_rx.recv(64)
        assert data[:4] == b"SPTK"
        t_ns, got = struct.unpack_from("<QI", data, 4)
        assert got == seq
        self.wire.append((data[:4], t_ns))
        if seq == CMD_TICK:
            hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 0, 3)
            self.tx.sendto(hb.pack(self.mav), ("127.0.0.1", self.fc1.port))
        return True

    def _advance_to(self, t: float) -> None:
        self.rx_at_advance.append((round(t, 6), self.fc1.rx_count))
        super()._advance_to(t)

    def close(self) -> None:
        super().close()
        for s in (self.lock_rx, self.vicon_rx, self.tx):
            s.close()


def _fly(tmp_path: Path, delay: int) -> StandInWorld:
    scenario = dataclasses.replace(SCENARIOS["hover"](), duration_s=N_TICKS * 0.01, faults=())
    world = StandInWorld(
        scenario, seed=1, work_dir=tmp_path, lift_feedforward=False, command_delay_ticks=delay, profile="ideal"
    )
    world.setup_stand_in()
    world.run(None)
    return world


@pytest.mark.parametrize("delay", [0, 1])
def test_each_arrival_mark_carries_exactly_the_vicon_frame_of_its_time(tmp_path: Path, delay: int) -> None:
    world = _fly(tmp_path, delay)
    assert world.dt_s == pytest.approx(0.01)
    # Vicon frame numbers start at 1 for t = 0 and count one per 100 Hz frame: the mark at t_k carries frame
    # k + 1. The frame of t = 0 goes out before the daemon is up, without a mark (a real daemon has not bound
    # its socket yet: lost; the stand-in's socket is there from the start, so it waits for the first mark)
    assert world.frames_at_tick == {1: {1, 2}} | {k: {k + 1} for k in range(2, N_TICKS + 1)}
    # per tick: the arrival mark of its time, then the tick
    expected = [(magic, k * 10_000_000) for k in range(1, N_TICKS + 1) for magic in (b"SPAT", b"SPTK")]
    assert world.wire == [(b"SPTK", 0), *expected]


@pytest.mark.parametrize(("delay", "first_step_to"), [(0, CMD_TICK + 1), (1, CMD_TICK + 2)])
def test_a_command_of_tick_k_acts_from_the_step_after_its_delay(tmp_path: Path, delay: int, first_step_to: int) -> None:
    world = _fly(tmp_path, delay)
    seen = [t for t, rx in world.rx_at_advance if rx >= 1]
    # delay 0: tick k's command is handled before the step [t_k, t_k+1]; delay 1: before [t_k+1, t_k+2]
    assert seen, world.rx_at_advance
    assert seen[0] == pytest.approx(first_step_to * 0.01)
    assert world.fc1.rx_count == 1


def test_command_delay_other_than_0_or_1_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="command_delay_ticks"):
        World(SCENARIOS["hover"](), seed=1, work_dir=tmp_path, lift_feedforward=False, command_delay_ticks=2)


def test_a_board_handles_only_what_it_collected() -> None:
    """The pipelined runner collects right after SPDN and handles later: a frame that arrives in between
    (the next tick's) waits for the next collect."""
    from sim.px4.fc1 import Fc1Board
    from sim.px4.params import ParamStore, load_params_file
    from spero_onboard.px4.params import default_param_file

    board = Fc1Board(port=0, params=ParamStore(load_params_file(default_param_file(1))), seed=1)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 0, 3)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        try:
            tx.sendto(hb.pack(mav), ("127.0.0.1", board.port))
            assert board.collect() == 1
            tx.sendto(hb.pack(mav), ("127.0.0.1", board.port))  # arrives after the collect
            assert board.handle_collected(0.0) == 1
            assert board.rx_count == 1
            assert board.handle_collected(0.01) == 0  # nothing collected since
            assert board.receive(0.02) == 1  # collect + handle: the late frame
            assert board.rx_count == 2
        finally:
            board.close()
