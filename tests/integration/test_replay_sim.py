"""The real thing: ``spero-onboard sim --scenario hover`` runs the daemon (a subprocess, lockstep, loopback)
with its logs on; its tlog reads back with pymavlink and holds both directions of both links, and
``spero-onboard replay`` reproduces the recorded state sequence exactly."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import collections
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]


def _cli(*args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "spero_onboard", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_sim_hover_logs_replay_exactly_and_the_tlog_holds_both_directions(tmp_path: Path) -> None:
    sim = _cli("sim", "--scenario", "hover", "--no-compare", "--quiet", "--out", str(tmp_path), timeout=110)
    # the scenario's verdict and report are the sim's business; this test needs the daemon's logs
    logs = tmp_path / "run" / "logs"
    runs = sorted(p for p in logs.iterdir() if p.is_dir()) if logs.is_dir() else []
    assert len(runs) == 1, sim.stdout[-2000:] + sim.stderr[-2000:]
    (run,) = runs
    tlog = mavutil.mavlink_connection(str(run / "flight-000.tlog"), dialect="common")
    seen: collections.Counter[tuple[int, int, str]] = collections.Counter()
    last = 0.0
    while (m := tlog.recv_match()) is not None:
        seen[(m.get_srcSystem(), m.get_srcComponent(), m.get_type())] += 1
        assert m._timestamp >= last
        last = m._timestamp
    tlog.close()
    for sysid in (1, 2):
        assert seen[(sysid, 1, "HEARTBEAT")] > 0  # in: the board
        assert seen[(sysid, 191, "HEARTBEAT")] > 0  # out: the daemon, as that board's companion
        assert seen[(sysid, 191, "ODOMETRY")] > 100
        assert seen[(sysid, 191, "TIMESYNC")] > 0
    assert seen[(1, 1, "RAW_RPM")] > 0
    assert seen[(2, 1, "RC_CHANNELS")] > 0
    dump = subprocess.run(
        [sys.executable, str(Path(sys.executable).parent / "mavlogdump.py"), "--types", "ODOMETRY",
         str(run / "flight-000.tlog")],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert dump.returncode == 0, dump.stderr[-2000:]
    lines = [x for x in dump.stdout.splitlines() if "ODOMETRY" in x]
    assert len(lines) == seen[(1, 191, "ODOMETRY")] + seen[(2, 191, "ODOMETRY")]  # mavlogdump reads them all too
    replay = _cli("replay", str(tmp_path / "run" / "logs"), timeout=60)
    assert replay.returncode == 0, replay.stdout[-3000:] + replay.stderr[-2000:]
    assert "reproduced exactly" in replay.stdout
    order = [s for s in ("DISARMED", "ARMED", "ROTOR_SPIN_UP", "VTOL") if f" {s}" in replay.stdout]
    assert order == ["DISARMED", "ARMED", "ROTOR_SPIN_UP", "VTOL"]
