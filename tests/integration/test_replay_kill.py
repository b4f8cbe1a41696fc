"""Flush on kill: a process recording a flight is SIGKILLed; what it leaves on disk replays exactly, the
tlog reads back with pymavlink up to the last flush point, and the KILL state's event line is there."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from pymavlink import mavutil

from spero_onboard.logs.replay import load_run, replay_run

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]

WRITER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from tests.unit.test_logs_support import record_session

    s = record_session(Path(sys.argv[1]), kill_at_s=4.25)  # returns with the logs open and unflushed
    print(s.run_dir, len(s.states), flush=True)
    sys.stdin.read()  # wait to be killed
    """
)


def test_sigkill_mid_flight_loses_at_most_one_flush_interval(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO), "MAVLINK20": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(tmp_path)],
        cwd=REPO,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line, proc.stderr.read() if proc.stderr else ""
        run_dir_text, ticks_text = line.split()
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
    run_dir = Path(run_dir_text)
    ticks = int(ticks_text)
    assert ticks == 424
    run = load_run(run_dir)
    assert ticks - 21 <= len(run.ticks) <= ticks  # at most 200 ms (the flush interval) of ticks lost
    report = replay_run(run)
    assert report.ok, report.summary()
    assert report.compared >= len(run.ticks) - 1
    events = [json.loads(x) for x in (run_dir / "events-000.jsonl").read_text().splitlines()]
    assert any(e["kind"] == "state" and e["state"] == "KILL" for e in events)  # flushed at once
    conn = mavutil.mavlink_connection(str(run_dir / "flight-000.tlog"), dialect="common")
    stamps = []
    while (m := conn.recv_match()) is not None:
        stamps.append(m._timestamp)
    conn.close()
    wall0 = 1_765_000_000.0
    assert stamps
    assert max(stamps) - wall0 >= 4.0  # the tlog holds everything up to the last flush point (>= 4.05 s)
    assert stamps == sorted(stamps)
