"""A runner killed with SIGKILL takes its daemon child with it (sim/world.py ``_die_with_parent``): no
`spero-onboard run` is left behind waiting for lockstep ticks. Linux only (prctl PR_SET_PDEATHSIG)."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(not hasattr(os, "pidfd_open"), reason="needs Linux pidfd_open"),
]

RUNNER = textwrap.dedent(
    """
    import signal, sys
    from pathlib import Path
    from sim.scenarios import SCENARIOS
    from sim.world import World
    world = World(SCENARIOS["hover"](), seed=1, work_dir=Path(sys.argv[1]), lift_feedforward=False)
    world.daemon.start()
    print(world.daemon.proc.pid, flush=True)
    signal.pause()
    """
)


def _exited_within(pid: int, timeout_s: float) -> bool:
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return True  # gone already
    try:
        readable, _, _ = select.select([fd], [], [], timeout_s)  # a pidfd becomes readable when it exits
        return bool(readable)
    finally:
        os.close(fd)


def test_sigkilled_runner_takes_its_daemon_with_it(tmp_path: Path) -> None:
    with subprocess.Popen([sys.executable, "-c", RUNNER, str(tmp_path)], stdout=subprocess.PIPE, text=True) as runner:
        try:
            assert runner.stdout is not None
            daemon_pid = int(runner.stdout.readline())
            assert not _exited_within(daemon_pid, 0.0)  # the daemon runs
            runner.send_signal(signal.SIGKILL)
            runner.wait(timeout=10)
            assert _exited_within(daemon_pid, 10.0), f"daemon {daemon_pid} outlived its SIGKILLed runner"
        finally:
            if runner.poll() is None:
                runner.kill()
