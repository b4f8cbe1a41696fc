"""``spero-onboard gains check`` / ``gains tune`` exit codes and output (SPEC section 9)."""

from __future__ import annotations

from pathlib import Path

import pytest

from spero_onboard.cli import main
from spero_onboard.control.gains import PRESETS, CascadedGains

pytestmark = pytest.mark.unit

BASE = """
[mocap]
body = "SPERO"
[fc1]
url = "udpout:127.0.0.1:14561"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:14562"
system_id = 2
"""


def _config(tmp_path: Path, control: str) -> str:
    path = tmp_path / "onboard.toml"
    path.write_text(BASE + "[control]\n" + control + "\n", encoding="utf-8")
    return str(path)


def test_check_defaults_exit_0_and_report_the_paper_preset(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gains", "check"]) == 0
    out = capsys.readouterr().out
    assert "all configured loops stable" in out
    assert "kp·kd > eta·ki" in out
    assert "largest |z| = " in out
    # the paper's cascaded preset is reported unstable when sampled, but is not an exit-1
    paper = out.split("== yaw, cascaded PI–PID (paper preset)")[1].split("\n== ")[0]
    assert "verdict: UNSTABLE" in paper
    assert "offending roots" in paper


def test_check_configured_paper_preset_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gains", "check", "--config", _config(tmp_path, 'yaw_gains = "paper"')]) == 1
    out = capsys.readouterr().out
    assert '1 configured loop(s) unstable: yaw, cascaded PI–PID (flown; preset yaw_gains = "paper")' in out


def test_check_explicit_gains_breaking_routh_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, "yaw_gains_explicit = [0.1, 0.1, 0.01, 0.01, 0.0]")
    assert main(["gains", "check", "--config", cfg]) == 1
    out = capsys.readouterr().out
    flown = out.split("== yaw, cascaded PI–PID (flown")[1].split("\n==")[0]
    assert "the paper's inequality" in flown
    assert "[FAILS]" in flown


def test_check_explicit_default_gains_exit_0(tmp_path: Path) -> None:
    flat = ", ".join(repr(g) for g in PRESETS["default"].as_flat())
    assert isinstance(PRESETS["default"], CascadedGains)
    assert main(["gains", "check", "--config", _config(tmp_path, f"yaw_gains_explicit = [{flat}]")]) == 0


def test_check_bad_config_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gains", "check", "--config", str(tmp_path / "missing.toml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_tune_prints_gains_and_j(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["gains", "tune", "--arch", "single", "--horizon-s", "0.3", "--maxiter", "5"]
    assert main([*argv, "--global-generations", "2", "--polish", "20"]) == 0
    captured = capsys.readouterr()
    assert "gains: PidGains(" in captured.out
    assert "J " in captured.out
    assert "sampled at 100 Hz the slowest mode decays at" in captured.out
    assert "%" in captured.err  # the progress bar
