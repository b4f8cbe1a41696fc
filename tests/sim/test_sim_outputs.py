"""`spero-onboard sim --out DIR` writes what SPEC section 9 lists: report.json, flight.tlog (a standard tlog of
every frame on both links, both directions), the trace and the plots; `spero-onboard plot DIR` redraws them."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from spero_onboard import __version__
from spero_onboard.cli import main
from spero_onboard.config import config_hash
from spero_onboard.provenance import git_commit

pytestmark = [pytest.mark.sim, pytest.mark.slow]


def test_sim_out_dir_has_report_tlog_and_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc = main(["sim", "--scenario", "hover", "--seed", "2", "--out", str(out)])
    captured = capsys.readouterr()
    printed = captured.out
    report = json.loads((out / "report.json").read_text())
    assert rc == (0 if report["passed"] else 1)
    assert report["scenario"] == "hover"
    assert report["seed"] == 2
    # the world flown, named; where the report came from (issue 15): version, the checkout's commit, the config
    assert report["profile"]["name"] == "room"
    prov = report["provenance"]
    assert prov["version"] == __version__
    assert prov["git_commit"] == git_commit()
    assert prov["config_hash"] == config_hash(out / "run" / "daemon.toml")
    # the progress, as plain lines when stderr is not a terminal: one every 10 s of simulated time
    lines = [ln for ln in captured.err.splitlines() if ln.startswith("  t ")]
    assert len(lines) >= 6, captured.err
    assert "/ 60 s" in lines[0]
    assert [s["state"] for s in report["states"]][:4] == ["DISARMED", "ARMED", "ROTOR_SPIN_UP", "VTOL"]
    assert "forward transition (s)" in printed  # the table against the paper
    for name in ("trajectory.png", "errors.png", "timeline.png", "trace.json"):
        assert (out / name).stat().st_size > 0, name

    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(out / "flight.tlog"))
    sources: set[tuple[int, int, str]] = set()
    while (msg := log.recv_match()) is not None:
        if msg.get_type() != "BAD_DATA":
            sources.add((msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type()))
    log.close()
    # in: both boards' telemetry; out: the daemon's heartbeat (as each FC's system id, component 191),
    # its ODOMETRY to both EKFs and its actuator commands to FC1
    assert (1, 1, "HEARTBEAT") in sources
    assert (2, 1, "HEARTBEAT") in sources
    assert (1, 191, "HEARTBEAT") in sources
    assert (2, 191, "HEARTBEAT") in sources
    assert (1, 191, "ODOMETRY") in sources
    assert (2, 191, "ODOMETRY") in sources
    assert (1, 191, "COMMAND_LONG") in sources
    assert (1, 1, "RAW_RPM") in sources

    for p in ("trajectory.png", "errors.png", "timeline.png"):
        (out / p).unlink()
    assert main(["plot", str(out)]) == 0
    assert (out / "errors.png").exists()
