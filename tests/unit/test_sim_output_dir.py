"""Where `spero-onboard sim` and `./scripts/sim` write (sim/cli.py ``output_dir``): a flight to out/SCENARIO, a
campaign to out/campaign-SCENARIO, unless given --out, so that flying another scenario or a campaign never
writes over the paper flight's outputs."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from sim.cli import output_dir
from spero_onboard.cli import build_parser

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parents[2]


def _out(*argv: str) -> Path:
    return output_dir(build_parser(("sim",)).parse_args(["sim", *argv]))


def test_each_scenario_and_each_campaign_has_its_own_default_directory() -> None:
    assert _out() == Path("out/bidirectional")
    assert _out("--scenario", "hover", "--seed", "2") == Path("out/hover")
    assert _out("--seeds", "1-20") == Path("out/campaign-bidirectional")
    assert _out("--scenario", "kill", "--seeds", "1-3") == Path("out/campaign-kill")
    assert _out("--scenario", "hover", "--out", "elsewhere") == Path("elsewhere")
    assert _out("--seeds", "1-2", "--out", "elsewhere") == Path("elsewhere")


def _scripts_sim(tmp_path: Path, env: dict[str, str]) -> list[str]:
    """What ./scripts/sim hands `spero-onboard`: the real script, its virtualenv step replaced by a
    `spero-onboard` that prints its arguments (the real one would fly a whole flight; cli.py is tested above)."""
    scripts = tmp_path / "repo" / "scripts"
    scripts.mkdir(parents=True)
    shutil.copy(ROOT / "scripts" / "sim", scripts / "sim")
    stub = tmp_path / "bin" / "spero-onboard"
    stub.parent.mkdir()
    stub.write_text("#!/usr/bin/env bash\nprintf '%s\\n' \"$@\"\n")
    stub.chmod(0o755)
    (scripts / "_venv.sh").write_text(f'PATH="{stub.parent}:$PATH"\n')
    run_env = {k: v for k, v in os.environ.items() if k != "SPERO_SIM_OUT"} | env
    got = subprocess.run(
        ["bash", str(scripts / "sim"), "--scenario", "hover", "--seed", "2"],
        capture_output=True,
        text=True,
        check=True,
        env=run_env,
        timeout=30,
    )
    return got.stdout.splitlines()


def test_scripts_sim_leaves_the_directory_to_the_command_unless_spero_sim_out_is_set(tmp_path: Path) -> None:
    assert _scripts_sim(tmp_path / "a", {}) == ["sim", "--scenario", "hover", "--seed", "2"]
    assert _scripts_sim(tmp_path / "b", {"SPERO_SIM_OUT": "out/mine"}) == [
        "sim",
        "--out",
        "out/mine",
        "--scenario",
        "hover",
        "--seed",
        "2",
    ]
