"""The config loader: TOML into frozen dataclasses, every problem at once, each naming its key."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from spero_onboard.config import load_config, parse_config, parse_config_all
from spero_onboard.config.loader import parse_into
from spero_onboard.core.states import Command
from spero_onboard.errors import ConfigError
from spero_onboard.px4.params import default_param_file
from tests.pki import rig_examples

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]

SPEC_EXAMPLE = """
vehicle = "spero1"            # names the zenoh key space spero/<vehicle>/...

[mocap]
source = "vicon"              # "vicon" | "natnet" | "zenoh"
listen = "0.0.0.0:51001"      # vicon: UDP bind; natnet: server address "host:1510" (data on 1511)
body = "SPERO"                # rigid body name (required)
rate_hz = 50                  # ODOMETRY rate to the EKF, <= 100
world = "flu"                 # "flu" (room x axis taken as north) | "enu" (room aligned to east-north-up)
euler = "XYZ"                 # Vicon angle convention, intrinsic X-Y-Z by default
origin_lla = [42.3601, -71.0942, 10.0]  # SET_GPS_GLOBAL_ORIGIN for both FCs (lat deg, lon deg, alt m)

[fc1]                         # stop-rotor board (required)
url = "udpout:127.0.0.1:14561"  # any pymavlink connection string
system_id = 1

[fc2]                         # PX4 VTOL board (required)
url = "udpout:127.0.0.1:14562"
system_id = 2

[ground]                      # zenoh ground link; absent = off
connect = ["tcp/127.0.0.1:7447"]  # zenoh endpoints; scouting is off unless `scouting = true`
"""

MINIMAL = """
[mocap]
body = "SPERO"
[fc1]
url = "udpout:127.0.0.1:14561"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:14562"
system_id = 2
"""


def _parse(text: str) -> object:
    return parse_config(tomllib.loads(text), "test.toml")


def _problems(text: str) -> list[str]:
    with pytest.raises(ConfigError) as info:
        _parse(text)
    return info.value.problems


def test_spec_section_9_example_parses_exactly() -> None:
    cfg = parse_config(tomllib.loads(SPEC_EXAMPLE), "spec")
    assert cfg.vehicle == "spero1"
    assert cfg.mocap.source == "vicon"
    assert cfg.mocap.listen == "0.0.0.0:51001"
    assert cfg.mocap.body == "SPERO"
    assert cfg.mocap.rate_hz == 50.0
    assert isinstance(cfg.mocap.rate_hz, float)  # float accepts an integer
    assert cfg.mocap.world == "flu"
    assert cfg.mocap.euler == "XYZ"
    assert cfg.mocap.origin_lla == (42.3601, -71.0942, 10.0)
    assert (cfg.fc1.url, cfg.fc1.system_id) == ("udpout:127.0.0.1:14561", 1)
    assert (cfg.fc2.url, cfg.fc2.system_id) == ("udpout:127.0.0.1:14562", 2)
    assert cfg.ground is not None
    assert cfg.ground.connect == ("tcp/127.0.0.1:7447",)
    assert cfg.ground.scouting is False
    assert cfg.sim is None
    assert cfg.fc1.baud == 921600
    assert cfg.fc1.heartbeat_timeout_s == 1.5


def test_absent_ground_is_off_and_defaults_fill_the_rest() -> None:
    cfg = parse_config(tomllib.loads(MINIMAL), "m")
    assert cfg.ground is None
    assert cfg.vehicle == "spero1"
    assert cfg.control.loop_hz == 100.0
    assert cfg.rc.mode_positions == (Command.NULL, Command.VTOL, Command.FORWARD_FLIGHT)
    assert cfg.daemon.dry_run is False
    assert cfg.daemon.props_off_confirmed is False


def test_unknown_key_names_it_and_suggests_the_closest() -> None:
    problems = _problems(MINIMAL.replace('body = "SPERO"', 'body = "SPERO"\nbodyy = "X"'))
    assert len(problems) == 1
    assert "mocap.bodyy: unknown key; did you mean 'body'?" in problems[0]
    assert "valid keys:" in problems[0]
    assert problems[0].startswith("test.toml: ")


def test_unknown_top_level_table_is_a_problem() -> None:
    problems = _problems(MINIMAL + "\n[geofense]\nenabled = true\n")
    assert any("geofense: unknown key; did you mean 'geofence'?" in p for p in problems)


def test_wrong_type_names_key_expected_form_and_value() -> None:
    problems = _problems(MINIMAL.replace("system_id = 1", 'system_id = "one"'))
    assert problems == ["test.toml: fc1.system_id: expected an integer, got 'one'"]


def test_boolean_is_not_an_integer_and_float_is_not_an_integer() -> None:
    problems = _problems(MINIMAL.replace("system_id = 1", "system_id = true") + "\n[rc]\nkill_channel = 5.5\n")
    assert "test.toml: fc1.system_id: expected an integer, got True" in problems
    assert "test.toml: rc.kill_channel: expected an integer, got 5.5" in problems


def test_missing_required_key_and_table() -> None:
    text = MINIMAL.replace('body = "SPERO"', "").replace('[fc2]\nurl = "udpout:127.0.0.1:14562"\nsystem_id = 2', "")
    problems = _problems(text)
    assert "test.toml: mocap.body: required key missing; add body = <a string>" in problems
    assert "test.toml: fc2: required table missing; add a [fc2] table" in problems


def test_every_problem_is_reported_at_once() -> None:
    text = """
[mocap]
bodyy = "SPERO"
[fc1]
url = "udpout:127.0.0.1:1"
system_id = "one"
[fc2]
system_id = 2
[geofence]
min_ned_m = [1, 2]
far_outside_action = "explode"
[control]
loop_hz = 0
"""
    problems = _problems(text)
    keys = [p.split(": ")[1] for p in problems]
    assert keys == [
        "mocap.bodyy",
        "mocap.body",
        "fc1.system_id",
        "fc2.url",
        "control.loop_hz",
        "geofence.min_ned_m",
        "geofence.far_outside_action",
    ]
    assert "expected one of 'kill', 'warn', got 'explode'" in problems[-1]
    assert "expected an array of 3 numbers, got 2 values" in problems[-2]


def test_section_validate_problems_carry_their_key() -> None:
    problems = _problems(MINIMAL.replace("system_id = 1", "system_id = 0"))
    assert any(p.startswith("test.toml: fc1.system_id: 0 must be 1..255") for p in problems)
    problems = _problems(MINIMAL.replace('url = "udpout:127.0.0.1:14561"', 'url = "serial0"'))
    assert any(p.startswith("test.toml: fc1.url: 'serial0' is not a pymavlink connection string") for p in problems)


def test_cross_section_check_same_system_id() -> None:
    problems = _problems(MINIMAL.replace("system_id = 2", "system_id = 1"))
    assert any("fc1.system_id and fc2.system_id are both 1" in p for p in problems)


def test_mocap_rate_above_100_is_refused_by_its_own_validate() -> None:
    problems = _problems(MINIMAL.replace('body = "SPERO"', 'body = "SPERO"\nrate_hz = 150'))
    assert any("mocap.rate_hz: 150 is above 100" in p for p in problems)


def test_enum_tuple_from_strings_and_bad_member() -> None:
    cfg = _parse(MINIMAL + '\n[rc]\nmode_positions = ["VTOL", "NULL", "FORWARD_FLIGHT"]\n')
    assert cfg.rc.mode_positions == (Command.VTOL, Command.NULL, Command.FORWARD_FLIGHT)  # type: ignore[attr-defined]
    problems = _problems(MINIMAL + '\n[rc]\nmode_positions = ["VTOL", "HOVER", "FORWARD_FLIGHT"]\n')
    assert any(p.startswith("test.toml: rc.mode_positions[1]: expected one of") for p in problems)


def test_sim_lockstep_address() -> None:
    cfg = _parse(MINIMAL + '\n[sim]\nlockstep = "127.0.0.1:45000"\n')
    assert cfg.sim is not None  # type: ignore[attr-defined]
    assert cfg.sim.lockstep_address() == ("127.0.0.1", 45000)  # type: ignore[attr-defined]
    problems = _problems(MINIMAL + '\n[sim]\nlockstep = "45000"\n')
    assert any("sim.lockstep: '45000' must be 'HOST:PORT'" in p for p in problems)


def test_physics_overrides_reach_vehicle_params() -> None:
    cfg = _parse(MINIMAL + "\n[physics]\nmass_kg = 3\n")
    assert cfg.physics.mass_kg == 3.0  # type: ignore[attr-defined]
    assert cfg.physics.i_rotor_z_kg_m2 == 0.0016  # type: ignore[attr-defined]


@dataclass(frozen=True, slots=True)
class _Inner:
    gain: float
    mode: Literal["a", "b"] = "a"


@dataclass(frozen=True, slots=True)
class _Outer:
    name: str
    inner: _Inner
    values: tuple[int, ...] = ()
    table: dict[str, float] = field(default_factory=dict)
    opt: int | None = None


def test_generic_loader_on_any_dataclass() -> None:
    problems: list[str] = []
    out = parse_into(
        _Outer, {"name": "x", "inner": {"gain": 2}, "values": [1, 2], "table": {"k": 1}, "opt": 3}, "t", problems
    )
    assert problems == []
    assert out == _Outer("x", _Inner(2.0), (1, 2), {"k": 1.0}, 3)
    problems = []
    assert parse_into(_Outer, {"inner": {"mode": "c"}, "values": [1, "2"], "opt": "x"}, "t", problems) is None
    assert problems == [
        "t.name: required key missing; add name = <a string>",
        "t.inner.gain: required key missing; add gain = <a number>",
        "t.inner.mode: expected one of 'a', 'b', got 'c'",
        "t.values[1]: expected an integer, got '2'",
        "t.opt: expected an integer, got 'x'",
    ]


def _example(name: str, tmp: Path) -> Path:
    """The example, with the rig's files (TLS, ground keys: docs/ground.md) made in ``tmp`` for onboard.toml."""
    return rig_examples(tmp)[0] if name == "onboard.toml" else ROOT / "examples" / name


@pytest.mark.parametrize("name", ["sim.toml", "onboard.toml"])
def test_examples_load(name: str, tmp_path: Path) -> None:
    cfg = load_config(_example(name, tmp_path))
    assert cfg.mocap.body == "SPERO"


def test_sim_example_is_loopback_only() -> None:
    cfg = load_config(ROOT / "examples" / "sim.toml")
    assert cfg.mocap.listen.startswith("127.0.0.1:")
    assert cfg.fc1.url.startswith("udpout:127.0.0.1:")
    assert cfg.fc2.url.startswith("udpout:127.0.0.1:")
    assert cfg.ground is not None
    assert cfg.ground.scouting is False
    assert all(ep.startswith("tcp/127.0.0.1:") for ep in cfg.ground.connect + cfg.ground.listen)
    assert cfg.sim is not None
    assert cfg.sim.lockstep_address() == ("127.0.0.1", 45000)


def test_bad_toml_and_missing_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[mocap\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="cannot read the file"):
        load_config(tmp_path / "absent.toml")


def _check_config(path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "spero_onboard", "check-config", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        check=False,
    )


def test_check_config_exit_codes(tmp_path: Path) -> None:
    for name in ("sim.toml", "onboard.toml"):
        done = _check_config(_example(name, tmp_path / name))
        assert done.returncode == 0, done.stderr
        assert "valid" in done.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace("system_id = 1", 'system_id = "one"').replace('body = "SPERO"', 'bdy = "S"'))
    done = _check_config(bad)
    assert done.returncode == 2
    assert "fc1.system_id: expected an integer, got 'one'" in done.stderr
    assert "mocap.bdy: unknown key; did you mean 'body'?" in done.stderr
    assert "mocap.body: required key missing" in done.stderr


@dataclass(frozen=True, slots=True)
class _Timing:
    min_s: float = 0.2
    timeout_s: float = 10.0


@dataclass(frozen=True, slots=True)
class _Modes:
    spin_up: _Timing = field(default_factory=lambda: _Timing(0.5, 6.0))
    other: _Timing = field(default_factory=_Timing)


def test_partial_sub_table_keeps_the_fields_default_instance() -> None:
    problems: list[str] = []
    out = parse_into(_Modes, {"spin_up": {"timeout_s": 8}}, "modes", problems)
    assert problems == []
    assert out == _Modes(_Timing(0.5, 8.0), _Timing(0.2, 10.0))  # min_s 0.5 from the field's default, not 0.2


def _all_problems(text: str) -> list[str]:
    return parse_config_all(tomllib.loads(text), "m")[1]


def test_the_yaw_stick_must_match_fc2s_parameter_file(tmp_path: Path) -> None:
    """The daemon's yaw target and FC2's yaw setpoint follow the same stick: a full-stick rate other than FC2's
    MPC_MAN_Y_MAX (from the parameter file the preflight checks on the board) is refused, naming the key and the
    fix; so is a clamp below the full stick."""
    assert not _all_problems(MINIMAL)  # the defaults match the shipped file
    problems = _all_problems(MINIMAL + "\n[rc]\nyaw_rate_max_rad_s = 1.0\n")
    named = [p for p in problems if p.startswith("m: rc.yaw_rate_max_rad_s: 1 rad/s") and "runs MPC_MAN_Y_MAX 90" in p]
    assert named, problems
    assert any("set rc.yaw_rate_max_rad_s = 1.5708" in p for p in problems), problems
    faster = default_param_file(2).read_text().replace("MPC_MAN_Y_MAX\t90.0", "MPC_MAN_Y_MAX\t57.2958")
    params = tmp_path / "fc2.params"
    params.write_text(faster)
    both = (
        MINIMAL
        + f'\n[px4]\nfc2_params = "{params}"\n[rc]\nyaw_rate_max_rad_s = 1.0\n[control]\nyaw_rate_max_rad_s = 1.0\n'
    )
    assert not _all_problems(both)  # a file and a config that agree
    clamp = _all_problems(MINIMAL + "\n[control]\nyaw_rate_max_rad_s = 1.0\n")
    assert any(p.startswith("m: control.yaw_rate_max_rad_s: 1 rad/s clamps the stick") for p in clamp), clamp


def test_the_yaw_sticks_filter_dead_zone_and_expo_must_match_fc2s(tmp_path: Path) -> None:
    """PX4's StickYaw locks the heading once the stick's rate, filtered with MPC_MAN_Y_TAU, has decayed; its
    stick is shaped with MAN_DEADZONE and a fixed 0.6 expo. The daemon mirrors each; a config that differs from
    FC2's file is refused, naming the key, FC2's parameter and the fix."""
    tau = _all_problems(MINIMAL + "\n[control]\nyaw_stick_tau_s = 0.2\n")
    assert any(
        p.startswith("m: control.yaw_stick_tau_s: 0.2 s") and "MPC_MAN_Y_TAU 0.08" in p and "= 0.08" in p for p in tau
    ), tau
    dz = _all_problems(MINIMAL + "\n[rc]\nyaw_deadband_us = 20\n")
    assert any(p.startswith("m: rc.yaw_deadband_us: 20 us") and "MAN_DEADZONE 0.1" in p and "= 50" in p for p in dz), dz
    expo = _all_problems(MINIMAL + "\n[rc]\nyaw_expo = 0.0\n")
    assert any(p.startswith("m: rc.yaw_expo: 0") and "= 0.6" in p for p in expo), expo
    # a file that sets other values, and a config that follows it
    text = default_param_file(2).read_text()
    text = text.replace("MPC_MAN_Y_TAU\t0.08", "MPC_MAN_Y_TAU\t0.2").replace("MAN_DEADZONE\t0.1", "MAN_DEADZONE\t0.04")
    params = tmp_path / "fc2.params"
    params.write_text(text)
    agree = f'\n[px4]\nfc2_params = "{params}"\n[control]\nyaw_stick_tau_s = 0.2\n[rc]\nyaw_deadband_us = 20\n'
    assert not _all_problems(MINIMAL + agree)
