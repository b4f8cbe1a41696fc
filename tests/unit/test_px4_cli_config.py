"""``px4 check``: which boards it talks to, and a bad config is exit 2 (nothing opened)."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from spero_onboard.px4 import cli_check

pytestmark = pytest.mark.unit


def _args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli_check.add_arguments(parser)
    return parser.parse_args(argv)


def test_targets_from_config_and_overrides(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text('[fc1]\nurl = "udpout:127.0.0.1:14561"\nsystem_id = 7\n[fc2]\nurl = "udpout:127.0.0.1:14562"\n')
    args = _args(["--config", str(f), "--fc2", "udpout:127.0.0.1:9"])
    data, cfg = cli_check._read_config(args.config)
    boards = cli_check.targets(args, data)
    assert [(b.fc, b.url, b.system_id) for b in boards] == [
        (1, "udpout:127.0.0.1:14561", 7),
        (2, "udpout:127.0.0.1:9", 2),
    ]
    assert cfg.param_retries >= 1


@pytest.mark.parametrize(
    ("table", "named"),
    [("param_retries = 0\n", "px4.param_retries"), ('fc1_param = "x"\n', "px4.fc1_param")],
)
def test_bad_px4_table_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, named: str) -> None:
    f = tmp_path / "c.toml"
    f.write_text('[fc1]\nurl = "udpout:127.0.0.1:14561"\n[px4]\n' + table)
    assert cli_check.run(_args(["--config", str(f)])) == 2
    assert named in capsys.readouterr().err


def test_no_board_is_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_check.run(_args([])) == 2
    assert "no board to check" in capsys.readouterr().err
