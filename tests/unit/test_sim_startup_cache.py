"""The sim's daemon starts as it does on the rig after its first start: its stability check answered from the
cache in its state directory (sim/world.py ``_warm_stability_cache``; the cache: spero_onboard/control/
stability_cache.py). A config the check refuses gets no cache, so the daemon still refuses it itself."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim.world import _warm_stability_cache
from spero_onboard.app.startup import startup_check
from spero_onboard.config import load_config
from spero_onboard.control.stability_cache import CACHE_NAME
from tests.unit.test_startup import _config, _imports

pytestmark = pytest.mark.unit


def test_the_daemon_started_by_the_sim_finds_its_check_passed_and_loads_no_numpy(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    _warm_stability_cache(load_config(cfg))
    assert (tmp_path / "state" / CACHE_NAME).is_file()
    assert "numpy" not in _imports(cfg)  # the daemon's run path: the check came from the cache


def test_a_config_the_check_refuses_gets_no_cache_and_the_daemon_still_refuses_it(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    # the paper's cascaded yaw gains: unstable sampled at 100 Hz (SPEC section 5; tests/unit/test_startup.py)
    cfg.write_text(cfg.read_text() + "[control]\nyaw_gains_explicit = [13.1, 0.002, 13.6, 0.036, 1.37e-5]\n")
    _warm_stability_cache(load_config(cfg))
    assert not (tmp_path / "state" / CACHE_NAME).exists()
    check = startup_check(cfg)
    assert check.config is None
    assert any("control.yaw_gains_explicit" in p for p in check.problems), check.problems
