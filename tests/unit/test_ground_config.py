"""``[ground]`` and ``[px4]`` config validation, the key file, and the MemoryGround port."""

from __future__ import annotations

from pathlib import Path

import pytest

from spero_onboard.core.states import FlightState
from spero_onboard.errors import ConfigError
from spero_onboard.ground.config import GroundConfig, ZenohTls, ground_from_toml, load_key, load_keys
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


def _key(path: Path, content: bytes, mode: int = 0o600) -> Path:
    path.write_bytes(content)
    path.chmod(mode)
    return path


def test_key_file(tmp_path: Path) -> None:
    short = _key(tmp_path / "short.key", b"abc\n")
    with pytest.raises(ValueError, match=r"need 16\.\.1024"):
        load_key(short)
    good = _key(tmp_path / "good.key", b"  0123456789abcdef0123  \n")
    assert load_key(good) == b"0123456789abcdef0123"
    assert GroundConfig(key_file=str(short)).validate()[0].startswith("ground.key_file:")
    with pytest.raises(ValueError, match="cannot read"):
        load_key(tmp_path / "missing.key")
    assert load_keys(GroundConfig(key_file=str(good))) == {"good": b"0123456789abcdef0123"}


def test_key_dir_one_key_per_sender(tmp_path: Path) -> None:
    d = tmp_path / "keys"
    d.mkdir()
    _key(d / "gcs-laptop.key", b"0123456789abcdef-laptop")
    _key(d / "pilot_2.key", b"0123456789abcdef-pilot2")
    (d / "README").write_text("not a key")
    cfg = GroundConfig(key_dir=str(d))
    assert cfg.validate() == []
    assert load_keys(cfg) == {"gcs-laptop": b"0123456789abcdef-laptop", "pilot_2": b"0123456789abcdef-pilot2"}


@pytest.mark.parametrize(
    ("files", "expected"),
    [
        ({"a.key": b"0123456789abcdef-same", "b.key": b"0123456789abcdef-same"}, "each sender needs its own key"),
        ({"bad id!.key": b"0123456789abcdef-xxxx"}, "rename the file"),
        ({"a.key": b"short"}, "need 16..1024"),
        ({"a.key": b"x" * 2000}, "need 16..1024"),
        ({}, "no <key id>.key file"),
        ({"a.key": (b"0123456789abcdef-open", 0o644)}, "chmod 600"),
    ],
)
def test_key_dir_problems_name_the_key_and_the_fix(tmp_path: Path, files: dict[str, object], expected: str) -> None:
    d = tmp_path / "keys"
    d.mkdir()
    for name, content in files.items():
        data, mode = content if isinstance(content, tuple) else (content, 0o600)
        assert isinstance(data, bytes)
        _key(d / name, data, int(mode))
    problems = GroundConfig(key_dir=str(d)).validate()
    assert len(problems) == 1, problems
    assert problems[0].startswith("ground.key_dir: ")
    assert expected in problems[0]


def test_missing_key_dir_is_named(tmp_path: Path) -> None:
    problems = GroundConfig(key_dir=str(tmp_path / "nope")).validate()
    assert problems == [f"ground.key_dir: {tmp_path / 'nope'}: cannot list it: No such file or directory"]


@pytest.mark.parametrize(
    ("cfg", "expected"),
    [
        (GroundConfig(replay_window_s=float("inf")), "ground.replay_window_s"),
        (GroundConfig(replay_window_s=float("nan")), "ground.replay_window_s"),
        (GroundConfig(replay_window_s=0.0), "ground.replay_window_s"),
        (GroundConfig(reply_timeout_s=float("nan")), "ground.reply_timeout_s"),
        (GroundConfig(command_rate_per_s=1e9), "ground.command_rate_per_s"),
        (GroundConfig(command_burst=0), "ground.command_burst"),
        (GroundConfig(operators=("gcs",)), "need [ground.tls] or [ground.usrpwd]"),
        (GroundConfig(operators=("bad name",), tls=ZenohTls(root_ca="x")), "ground.operators"),
        (GroundConfig(listen=("tcp/127.0.0.1:7447",), tls=ZenohTls(root_ca="x")), "use 'tls/HOST:PORT'"),
    ],
)
def test_ranges_and_security_tables_are_checked(cfg: GroundConfig, expected: str) -> None:
    assert any(expected in p for p in cfg.validate()), cfg.validate()


def test_security_tables_are_named_with_their_key(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text('[ground]\nlisten = ["tls/127.0.0.1:7447"]\nconnect = []\n'
                 '[ground.tls]\nroot_ca = "/nonexistent/ca.pem"\n[ground.usrpwd]\nuser = "gcs"\n')  # fmt: skip
    with pytest.raises(ConfigError) as info:
        ground_from_toml(f)
    text = "\n".join(info.value.problems)
    assert "ground.tls.root_ca: /nonexistent/ca.pem: cannot read it" in text
    assert "ground.tls.certificate: missing" in text
    assert "ground.usrpwd.user: give both user and password_file" in text


def test_tls_files_must_be_pem_and_the_key_private(tmp_path: Path) -> None:
    cert = tmp_path / "c.pem"
    cert.write_text("-----BEGIN CERTIFICATE-----\nMIIB\n-----END CERTIFICATE-----\n")
    key = _key(tmp_path / "k.pem", b"-----BEGIN PRIVATE KEY-----\nMIIE\n-----END PRIVATE KEY-----\n", 0o644)
    junk = tmp_path / "junk.pem"
    junk.write_text("hello")
    tls = ZenohTls(root_ca=str(junk), certificate=str(cert), private_key=str(key))
    problems = tls.validate()
    assert any(p.startswith("root_ca: ") and "not a PEM certificate" in p for p in problems)
    assert any(p.startswith("private_key: ") and "chmod 600" in p for p in problems)
    key.chmod(0o600)
    assert ZenohTls(root_ca=str(cert), certificate=str(cert), private_key=str(key)).validate() == []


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
