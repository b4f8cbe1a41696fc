"""`spero-onboard actuators test` puts back the set it moved (issue 15), against the emulated PX4 boards
(sim/px4, real UDP on 127.0.0.1, the boards on their own real-time thread as for any outside tool).

FC1 armed: the value found is read from FC1's own output (SERVO_OUTPUT_RAW, mapped back through its
PWM_MAIN_MINn/MAXn) and restored exactly; FC1 disarmed: PX4 outputs the disarmed PWM, so the set goes to the
value the daemon commands on arming. The tilt servos and the CoP rail included (their kill value is NaN =
hold, which the old `--hold` could not restore)."""

from __future__ import annotations

import argparse
import contextlib
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from sim.px4.realtime import RealtimeSim
from spero_onboard.app import cli_actuators
from tests.conftest import free_udp_port
from tests.integration.test_daemon import write_config

pytestmark = pytest.mark.integration


@pytest.fixture
def boards() -> Iterator[RealtimeSim]:
    sim = RealtimeSim(free_udp_port(), free_udp_port())
    try:
        yield sim
    finally:
        sim.close()


@contextlib.contextmanager
def running(sim: RealtimeSim) -> Iterator[None]:
    """The boards on their own real-time thread while the command runs (as for any outside tool)."""
    stop = threading.Event()
    thread = threading.Thread(target=sim.run, kwargs={"stop": stop}, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(5.0)


def _as_a_previous_user(sim: RealtimeSim, set_index: int, value: float, arm: bool) -> None:
    """What an earlier user (the daemon, a calibration) left on FC1: ``value`` latched on set ``set_index``
    (0-based), FC1 armed or not. Set on the emulated board itself, before its thread runs: over UDP it would
    make the test the board's partner, which PX4 keeps for the whole run (and then answers only it)."""
    sim.fc1.actuator_values[set_index] = value
    sim.fc1.armed = arm


def _args(config: Path, *argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli_actuators.add_arguments(parser)
    return parser.parse_args(["--config", str(config), *argv])


def _config(tmp: Path, sim: RealtimeSim) -> Path:
    return write_config(tmp, sim.fc1.port, sim.fc2.port, "props_off_confirmed = true")


@pytest.mark.parametrize(("name", "index"), [("cb_tilt_left", 3), ("cop_rail", 5)])
def test_armed_the_set_goes_back_to_what_fc1_was_outputting(
    boards: RealtimeSim, tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, index: int
) -> None:
    _as_a_previous_user(boards, index, 0.4, arm=True)
    with running(boards):
        rc = cli_actuators.run(_args(_config(tmp_path, boards), name, "-0.9", "--hold", "0.3"))
    out = capsys.readouterr().out
    assert rc == 0, out
    assert f"found at +0.400: FC1's output MAIN{index + 1} = 1700 us (SERVO_OUTPUT_RAW" in out
    assert "-0.900 accepted by fc1 (armed: the output moves)" in out
    assert "restored to +0.400" in out
    assert boards.fc1.actuator_values[index] == pytest.approx(0.4)  # the board's latched value, as found
    assert boards.fc1.actuator_commands == 2  # the test's and the restore


def test_disarmed_the_set_goes_to_the_value_the_daemon_commands_on_arming(
    boards: RealtimeSim, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _as_a_previous_user(boards, 4, 0.25, arm=False)
    with running(boards):
        rc = cli_actuators.run(_args(_config(tmp_path, boards), "cb_tilt_right", "0.6", "--hold", "0.1"))
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "FC1 is disarmed: PX4 outputs the disarmed PWM, the latched value cannot be read" in out
    assert boards.fc1.actuator_values[4] == pytest.approx(1.0)  # -z opposite, the ARMED configuration


def test_leave_keeps_the_test_value_and_says_so(
    boards: RealtimeSim, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with running(boards):
        rc = cli_actuators.run(_args(_config(tmp_path, boards), "cop_rail", "0.5", "--leave"))
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "LEFT at +0.500 on FC1 (--leave)" in out
    assert boards.fc1.actuator_values[5] == pytest.approx(0.5)
