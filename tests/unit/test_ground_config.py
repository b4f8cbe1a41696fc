"""``[ground]`` and ``[px4]`` config validation, the key file, and the MemoryGround port."""

from __future__ import annotations

from pathlib import Path

import pytest

from spero_onboard.core.states import FlightState
from spero_onboard.errors import ConfigError
from spero_onboard.ground.config import GroundConfig, ground_from_toml, load_key
from spero_onboard.ground.link import GroundPort, MemoryGround, zenoh_config
from spero_onboard.ground.protocol import GroundCommand, GroundCommandKind
from spero_onboard.px4.config import Px4Config
from spero_onboard.px4.params import default_param_file

pytestmark = pytest.mark.unit


def test_defaults_are_valid_and_scouting_is_off() -> None:
    cfg = GroundConfig()
    assert cfg.validate() == []
    assert cfg.scouting is False
    conf = zenoh_config(cfg.connect, cfg.listen, cfg.scouting)
    assert '"enabled":false' in conf.get_json("scouting/multicast").replace(" ", "")
    assert conf.get_json("listen/endpoints").replace(" ", "") == "[]"


def test_every_problem_is_named() -> None:
    cfg = GroundConfig(connect=("127.0.0.1:7447", "tcp/127.0.0.1:70000"), reply_timeout_s=0.0, vehicle="a/b")
    problems = cfg.validate()
    assert any("ground.connect: '127.0.0.1:7447'" in p for p in problems)
    assert any("port must be 1..65535" in p for p in problems)
    assert any("ground.reply_timeout_s" in p for p in problems)
    assert any("ground.vehicle" in p for p in problems)


def test_no_endpoint_without_scouting_is_a_problem() -> None:
    assert GroundConfig(connect=(), listen=()).validate() != []
    assert GroundConfig(connect=(), listen=(), scouting=True).validate() == []


def test_key_file(tmp_path: Path) -> None:
    short = tmp_path / "short.key"
    short.write_bytes(b"abc\n")
    with pytest.raises(ValueError, match="at least 16"):
        load_key(short)
    good = tmp_path / "good.key"
    good.write_bytes(b"  0123456789abcdef0123  \n")
    assert load_key(good) == b"0123456789abcdef0123"
    assert GroundConfig(key_file=str(short)).validate()[0].startswith("ground.key_file:")
    with pytest.raises(ValueError, match="cannot read"):
        load_key(tmp_path / "missing.key")


def test_ground_from_toml(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text('vehicle = "v7"\n[ground]\nconnect = ["tcp/127.0.0.1:7000"]\nreply_timeout_s = 1.5\n')
    vehicle, cfg = ground_from_toml(f)
    assert vehicle == "v7"
    assert cfg.connect == ("tcp/127.0.0.1:7000",)
    assert cfg.reply_timeout_s == 1.5
    f.write_text('[ground]\nconect = ["tcp/127.0.0.1:7000"]\nlisten = "x"\n')
    with pytest.raises(ConfigError) as info:
        ground_from_toml(f)
    assert len(info.value.problems) == 2


def test_px4_config_paths_and_validation(tmp_path: Path) -> None:
    assert Px4Config().param_file(1) == default_param_file(1)
    assert Px4Config().validate() == []
    own = tmp_path / "mine.params"
    own.write_text("1\t1\tX\t1\t6\n")
    assert Px4Config(fc2_params=str(own)).param_file(2) == own
    problems = Px4Config(fc1_params=str(tmp_path / "nope"), param_retries=0, origin_track_tol_m=-1).validate()
    assert len(problems) == 3


def test_memory_ground_is_a_ground_port() -> None:
    mem = MemoryGround()
    port: GroundPort = mem
    mem.push(GroundCommand(GroundCommandKind.KILL, "g", 1, "id1"))
    cmds = port.poll_commands()
    assert [c.kind for c in cmds] == [GroundCommandKind.KILL]
    assert port.poll_commands() == []
    port.reply(cmds[0], True, "kill")
    port.publish_state(FlightState.KILL, "ground kill", 3.0)
    assert mem.replies[0].accepted
    assert mem.published == [("state", {"t_s": 3.0, "state": "KILL", "state_num": 10, "reason": "ground kill"})]
