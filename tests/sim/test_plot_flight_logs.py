"""`spero-onboard plot` on the daemon's OWN logs of a `spero-onboard run` against the sim (not the sim's trace):
the paper's figures and the per-phase RMSE table, which agree with the sim's report; and the boards' ULog files
aligned on the daemon's timeline by the TIMESYNC offset (issue 15).

One flight for the module: the `fc2-reboot` scenario, the paper's bidirectional flight after FC2 rebooted on
the ground, so FC2's boot clock runs 4 s behind the daemon's (the emulator's reboot takes 3 s, from t = 1 s)
and the tlog holds two FC2 boots: the alignment has something to find.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sim.record import SimRecord
from sim.report import build_report
from sim.scenarios import SCENARIOS
from sim.world import run_scenario
from spero_onboard.cli import main
from spero_onboard.core.states import VtolMode
from spero_onboard.logs.flight_data import Flight, read_run
from spero_onboard.logs.tlog import read_frames
from tests.ulog_writer import write_ulog

# one sim flight (about 115 s of lockstep) for the whole module: a generous limit, the machine may be busy
pytestmark = [pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(1200)]

#: The plot and the report compute the same error (analysis/paper_error.py) over the same phases
#: (analysis/phases.py); what differs is the data each has. The report: the mocap's capture at every 100 Hz tick
#: against FC2's setpoint, FC2's VTOL state and the daemon's state (as FC2 saw it) at that tick, airborne by the
#: plant's ground contact. The logs: the ODOMETRY the daemon relayed (50 Hz of the 100 Hz capture, ~1.5 % lost
#: on the room's WiFi) stamped at arrival (the sim's config has mocap.latency_s = 0: 8-20 ms after capture),
#: against FC2's 10 Hz POSITION_TARGET_LOCAL_NED / ATTITUDE_TARGET stream interpolated to that stamp, FC2's
#: landed and VTOL state at 5 Hz (EXTENDED_SYS_STATE), the states at the events log's ticks (2 ticks before
#: FC2 sees them). Replacing the report's data by the logs' one piece at a time (seed 1): the 50 Hz sampling
#: moves the RMSE of a short state by up to 1.4 mm (DECELERATION_PREPARATION is 0.65 s: 32 samples), the two
#: ticks of the states another 1.5 mm there (2.4 mm in all, x); FC2's land detector calling the touchdown
#: 0.65 s after the ground contact adds those samples to (f): 3.7 mm of its 34 mm z RMSE (11 %). ABS_TOL
#: covers the sampling of the short states, REL_TOL the touchdown's share of a long phase, with margin: the
#: seed-1 flight needs 2 % beside 3 mm. A definition that differs (FC2's attitude setpoint instead of level in
#: MC: 2x in roll over the transitions) or a commanded pose 2 cm off fails (test_the_agreement_check_can_fail).
ABS_TOL = 0.003  # m or rad
REL_TOL = 0.10
FC2_REBOOT_S = 1.0 + 3.0  # the fault's time + the emulator's reboot_duration_s (sim/px4/README.md)


@pytest.fixture(scope="module")
def sim_flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], SimRecord]:
    out = tmp_path_factory.mktemp("fc2-reboot")
    scenario = SCENARIOS["fc2-reboot"]()
    rec, info = run_scenario(scenario, seed=1, realtime=False, out_dir=out, lift_feedforward=True, progress=None)
    report = build_report(rec, scenario, sim_time_s=info.sim_time_s, no_ff=None, versions=info.versions)
    (run_dir,) = sorted((out / "run" / "logs").iterdir())
    return run_dir, report, rec


@pytest.fixture(scope="module")
def flight(sim_flight: tuple[Path, dict[str, Any], SimRecord]) -> tuple[Path, dict[str, Any]]:
    return sim_flight[0], sim_flight[1]


@pytest.fixture(scope="module")
def logs(flight: tuple[Path, dict[str, Any]]) -> Flight:
    """The flight as read from the daemon's logs (once: tests that change it take a copy)."""
    return read_run(flight[0])


def _agree(got: float | None, want: float) -> bool:
    return got is not None and abs(got - want) <= ABS_TOL + REL_TOL * abs(want)


def _pairs(table: dict[str, Any], report: dict[str, Any]) -> list[tuple[str, float | None, float]]:
    """(what, the plot's table, the report's) for every figure of the report's per-state and per-phase tables."""
    out: list[tuple[str, float | None, float]] = []
    for state, want in report["rmse"].items():
        got = table["states"].get(state, {})
        out += [(f"{state} {k}", got.get(k), v) for k, v in want.items()]
    phases = {p["phase"]: p for p in table["phases"]}
    for name, want in report["rmse_by_phase"].items():
        got = phases.get(name[0], {})
        out += [(f"({name[0]}) {k}", got.get(k), v) for k, v in want.items() if k != "duration_s"]
    (hover,) = [p for p in table["phases"] if p["phase"] == "b"]
    out += [(f"(b) {k}", hover[k], v) for k, v in report["hover_rmse"].items() if k != "duration_s"]
    return out


def _disagreements(table: dict[str, Any], report: dict[str, Any]) -> list[str]:
    return [f"{what}: {got} vs {want}" for what, got, want in _pairs(table, report) if not _agree(got, want)]


def _png_has_content(path: Path) -> bool:
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    return path.stat().st_size > 20_000 and img.shape[0] > 300 and float(np.std(img[..., :3])) > 0.05


def test_plot_on_the_daemons_logs_makes_the_papers_figures_and_agrees_with_the_report(
    flight: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    run_dir, report = flight
    assert report["passed"], [e for e in report["expectations"] if not e["passed"]]
    assert not (run_dir / "trace.json").exists()  # the daemon's own logs only
    assert main(["plot", str(run_dir), "--out", str(tmp_path)]) == 0
    for name in ("trajectory.png", "errors.png", "timeline.png", "transitions.png"):
        assert _png_has_content(tmp_path / name), name
    table = json.loads((tmp_path / "rmse.json").read_text())
    assert [p["phase"] for p in table["phases"]] == ["a", "b", "c", "d", "e", "f"]
    assert "(a) takeoff" in (tmp_path / "rmse.md").read_text()
    # the phases' boundaries are the states' (the report's, on the same sim clock), within a tick
    starts = {s["state"]: s["t_enter_s"] for s in report["states"]}
    phases = {p["phase"]: p for p in table["phases"]}
    assert phases["c"]["t_start_s"] == pytest.approx(starts["DECELERATION_PREPARATION"], abs=0.03)
    assert phases["d"]["t_start_s"] == pytest.approx(starts["FORWARD_FLIGHT"], abs=0.03)
    assert phases["e"]["t_start_s"] == pytest.approx(starts["VTOL_INITIATION"], abs=0.03)
    assert _disagreements(table, report) == []


def test_the_sims_own_plot_is_the_report_exactly(sim_flight: tuple[Path, dict[str, Any], SimRecord]) -> None:
    """The same data (the trace), the same error and phases: the same figures, to the last digit."""
    from sim.plots import flight_from_sim
    from spero_onboard.analysis.flight_plots import rmse_table

    _, report, rec = sim_flight
    pairs = _pairs(rmse_table(flight_from_sim(rec)), report)
    assert len(pairs) > 6 * 6 * 2
    assert [p for p in pairs if p[1] != p[2]] == []


def test_the_agreement_check_can_fail(flight: tuple[Path, dict[str, Any]], logs: Flight) -> None:
    from spero_onboard.analysis.flight_plots import rmse_table

    _, report = flight
    assert _disagreements(rmse_table(logs), report) == []
    f = dataclasses.replace(logs, sp_pos_ned_m=logs.sp_pos_ned_m.copy())
    f.sp_pos_ned_m[:, 0] += 0.02  # a commanded position 2 cm off (a frame or timing bug)
    bad = _disagreements(rmse_table(f), report)
    assert any(" x_m" in b for b in bad), bad
    # the plot's old definition: roll and pitch against FC2's attitude setpoint in MC too (the tilt FC2's
    # position controller asks for, not the pilot's command); here: as if FC2 flew FW throughout
    g = dataclasses.replace(logs, vtol_state=np.full_like(logs.vtol_state, int(VtolMode.FW)))
    bad = _disagreements(rmse_table(g), report)
    assert any("roll_rad" in b for b in bad), bad
    assert any("pitch_rad" in b for b in bad), bad


def _fc2_local_positions(run_dir: Path, f: Flight) -> tuple[list[int], list[float], list[float]]:
    """FC2's LOCAL_POSITION_NED as the tlog holds them: board time (us), z, and the daemon clock at receipt."""
    from pymavlink.dialects.v20 import common as mavlink

    mav = mavlink.MAVLink(None)
    frames, problem = read_frames(run_dir / "flight-000.tlog", frozenset({mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED}))
    assert problem == ""
    board: list[int] = []
    z: list[float] = []
    rx: list[float] = []
    for fr in frames:
        if fr.src_system == 2:
            m = mav.decode(bytearray(fr.raw))
            board.append(int(m.time_boot_ms) * 1000)
            z.append(float(m.z))
            rx.append((fr.t_us * 1000 - f.epoch_offset_ns - f.t0_ns) / 1e9)
    return board, z, rx


def test_the_boards_clocks_from_the_sims_own_logs(logs: Flight) -> None:
    fc1, fc2 = logs.clocks["fc1"], logs.clocks["fc2"]
    assert len(fc1.boots) == 1
    assert abs(fc1.offset_ns(0)) < 1_000_000  # booted with the daemon's clock (the sim's lockstep)
    assert len(fc2.boots) == 2  # the reboot
    assert fc2.offset_ns(1) / 1e9 == pytest.approx(FC2_REBOOT_S, abs=0.02)


def _ulog_from_tlog(run_dir: Path, f: Flight, path: Path, offset_us: int | None) -> tuple[list[float], list[float]]:
    """A ULog of FC2's second boot made from what FC2 sent (its own time stamps, as PX4 logs them)."""
    board, z, rx = _fc2_local_positions(run_dir, f)
    start = max(i for i in range(1, len(board)) if board[i] < board[i - 1])  # the second boot
    rows = [(b, 0.0, 0.0, zz) for b, zz in zip(board[start:], z[start:], strict=True)]
    topics: dict[str, list[Any]] = {"vehicle_local_position": rows}
    if offset_us is not None:
        topics["timesync_status"] = [(b, 0, offset_us, offset_us, 300, 1) for b in board[start::50]]
    write_ulog(path, topics)
    return rx[start:], z[start:]


@pytest.mark.parametrize("own_offset", [None, "right", "wrong"])
def test_a_boards_ulog_lands_on_the_daemons_timeline(
    flight: tuple[Path, dict[str, Any]],
    logs: Flight,
    tmp_path: Path,
    own_offset: str | None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from spero_onboard.logs.ulog import merge_ulog

    run_dir, _ = flight
    # PX4's timesync_status.estimated_offset is the board clock minus the companion's (here -4 s)
    # "wrong": a ulog whose offset is 5 s off (another flight's?): aligned on the tlog's, and said
    offset_us = {None: None, "right": -round(FC2_REBOOT_S * 1e6), "wrong": 1_000_000}[own_offset]
    ulg = tmp_path / "fc2.ulg"
    rx, z = _ulog_from_tlog(run_dir, logs, ulg, offset_us)
    b = merge_ulog(logs, "fc2", ulg)
    t = b.topics["vehicle_local_position"]["t_s"]
    # each of FC2's samples sits where the daemon received it: the same tick (lockstep, 10 ms)
    lag = np.asarray(rx) - t
    assert float(np.max(np.abs(lag))) <= 0.0101
    assert np.allclose(b.topics["vehicle_local_position"]["z"], z, atol=1e-6)
    if own_offset == "wrong":
        assert any("differ by" in n for n in b.notes)
    else:
        assert b.notes == []
        assert ("timesync_status" in b.offset_source) == (own_offset == "right")
    assert b.offset_ns / 1e9 == pytest.approx(FC2_REBOOT_S, abs=0.02)
    # and the plot: the merged timeline beside the paper's figures
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "plots"), "--fc2-ulog", str(ulg)]) == 0
    assert _png_has_content(tmp_path / "plots" / "merged.png")
    assert "fc2:" in capsys.readouterr().out


def test_plot_refuses_what_is_not_a_flight(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(tmp_path)]) == 2
    assert "holds no flight" in capsys.readouterr().out
    (tmp_path / "x.ulg").write_bytes(b"not a ulog")
    assert main(["plot", str(tmp_path), "--fc2-ulog", str(tmp_path / "missing.ulg")]) == 2
