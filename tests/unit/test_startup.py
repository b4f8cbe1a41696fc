"""Issue 16, start-up: what ``spero-onboard run`` imports and the cached stability check.

The run path (the command line for ``run``, the daemon built from a config, its logs) imports no numpy, scipy,
matplotlib, sim, analysis or replay module, no zenoh without a ground link, and of pymavlink's dialects only
MAVLink 2 ``common``; the stability check runs (numpy) only when its cache beside the state file has no pass
for exactly these gains, rate, delay, lag, margin and check."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from spero_onboard.control.config import ControlConfig
from spero_onboard.control.gains import CascadedGains
from spero_onboard.control.stability_cache import CACHE_NAME, CachedStabilityCheck
from spero_onboard.control.yaw import resolve_yaw_gains
from spero_onboard.errors import StabilityError

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN = ("numpy", "scipy", "matplotlib", "sim", "zenoh", "mavsdk", "spero_onboard.analysis",
             "spero_onboard.logs.replay", "pymavlink.dialects.v20.all", "pymavlink.dialects.v10.all")  # fmt: skip

PROBE = """
import json, sys
from spero_onboard.cli import _command_of, build_parser
build_parser(_command_of(["run", "--config", sys.argv[1]]))
from spero_onboard.app.cli import run  # what the run command's module brings
from spero_onboard.app.daemon import Daemon
from spero_onboard.config import load_config
from spero_onboard.logs.flight import attach_logs
daemon = Daemon(load_config(sys.argv[1]))
logs = attach_logs(daemon, sys.argv[1])
logs.close()
print(json.dumps({"modules": sorted(sys.modules)}))
"""


def _config(tmp: Path) -> Path:
    cfg = tmp / "run.toml"
    cfg.write_text(
        f"""
[mocap]
body = "SPERO"
[fc1]
url = "udpout:127.0.0.1:14561"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:14562"
system_id = 2
[daemon]
state_file = "{tmp}/state/state.json"
log_dir = "{tmp}/logs"
"""
    )
    (tmp / "state").mkdir()
    return cfg


def _imports(cfg: Path) -> list[str]:
    out = subprocess.run([sys.executable, "-c", PROBE, str(cfg)], capture_output=True, text=True, cwd=ROOT, check=True)
    return list(json.loads(out.stdout.splitlines()[-1])["modules"])


def test_the_run_path_imports_none_of_the_heavy_or_offline_modules(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    first = _imports(cfg)  # no cached pass yet: the check runs, with numpy
    assert "numpy" in first
    assert (tmp_path / "state" / CACHE_NAME).is_file()
    mods = _imports(cfg)  # the daemon's next start
    bad = [m for m in mods if any(m == f or m.startswith(f + ".") for f in FORBIDDEN)]
    assert bad == []
    assert "pymavlink.dialects.v20.common" in mods


GAINS = CascadedGains.from_flat(13.1, 0.002, 13.6, 0.036, 1.37e-5)  # the paper's set: unstable sampled at 100 Hz
CTRL = ControlConfig()
ARGS = (0.0345, CTRL.loop_hz, CTRL.actuator_delay_ticks, 0.04)  # I_body z, the default rate, delay, motor lag


def test_a_pass_is_cached_and_anything_that_decides_it_is_a_new_key(tmp_path: Path) -> None:
    check = CachedStabilityCheck(tmp_path)
    ok = resolve_yaw_gains(CTRL)  # the gains the daemon flies by default
    m = CTRL.stability_target()
    half = replace(m, min_decay_per_s=m.min_decay_per_s / 2)
    check(ok, *ARGS, target=m)
    assert not check.hit
    check(ok, *ARGS, target=m)
    assert check.hit
    check(ok, *ARGS, target=half)  # the margin decides it too
    assert not check.hit
    check(replace(ok, inner=replace(ok.inner, kp=ok.inner.kp * 1.01)), *ARGS, target=half)
    assert not check.hit
    (tmp_path / CACHE_NAME).write_bytes(b"\xff\xfe corrupt")
    check(ok, *ARGS, target=m)  # an unreadable cache only means the check runs
    assert not check.hit
    check(ok, *ARGS, target=m)
    assert check.hit


def test_failing_gains_fail_every_time_and_are_never_cached(tmp_path: Path) -> None:
    check = CachedStabilityCheck(tmp_path)
    for _ in range(2):  # the paper's cascaded yaw gains are unstable sampled at 100 Hz (SPEC section 5)
        with pytest.raises(StabilityError):
            check(GAINS, *ARGS, target=CTRL.stability_target())
        assert not check.hit
    assert not (tmp_path / CACHE_NAME).exists()
