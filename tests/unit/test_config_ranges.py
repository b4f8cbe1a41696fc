"""Every config field has a finite, physically meaningful range checked with its key and the fix (issue 14,
"config"), ``check-config`` reports every problem of a file at once, and it runs exactly what ``run`` runs
before it opens any connection (issue 15): the two commands agree on a corpus of configs."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import tomllib
import typing
from pathlib import Path
from typing import Any

import pytest

from spero_onboard.cli import main
from spero_onboard.config import parse_config
from spero_onboard.config.schema import Config
from spero_onboard.errors import ConfigError
from tests.pki import rig_examples

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]

BASE = """
[mocap]
body = "SPERO"
[fc1]
url = "udpout:127.0.0.1:14561"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:14562"
system_id = 2
[ground]
connect = ["tcp/127.0.0.1:7447"]
"""

TIMING = "checked by spero_onboard/mocap/config.py ([mocap])"
GROUND = "checked by spero_onboard/ground/config.py ([ground])"

# (section, key = value, the key the problem must name, owner when another engineer fixes it). 46 values.
BAD_VALUES: list[tuple[str, str, str, str]] = [
    ("fc1", "reconnect_s = nan", "fc1.reconnect_s", ""),
    ("fc2", "heartbeat_timeout_s = inf", "fc2.heartbeat_timeout_s", ""),
    ("fc1", "command_timeout_s = 1e9", "fc1.command_timeout_s", ""),
    ("fc1", "baud = 0", "fc1.baud", ""),
    ("fc2", 'url = "udpout:127.0.0.1:70000"', "fc2.url", ""),
    ("fc1", "heartbeat_hz = 1e6", "fc1.heartbeat_hz", ""),
    ("fc1", "command_retries = 1000000", "fc1.command_retries", ""),
    ("rc", "kill_above_us = 99999", "rc.kill_above_us", ""),
    ("rc", "loss_timeout_s = inf", "rc.loss_timeout_s", ""),
    ("rc", "arm_above_us = 0", "rc.arm_above_us", ""),
    ("rc", "yaw_rate_max_rad_s = nan", "rc.yaw_rate_max_rad_s", ""),
    ("rc", "valid_min_us = -5", "rc.valid_min_us", ""),
    ("rc", "kill_channel = 19", "rc.kill_channel", ""),
    ("rc", "yaw_span_us = 1000000", "rc.yaw_span_us", ""),
    ("rc", "mode_high_above_us = 5000", "rc.mode_high_above_us", ""),
    ("geofence", "min_ned_m = [-inf, -4.0, -3.0]", "geofence.min_ned_m", ""),
    ("geofence", "max_ned_m = [4.0, 4.0, inf]", "geofence.max_ned_m", ""),
    ("geofence", "kill_margin_m = nan", "geofence.kill_margin_m", ""),
    ("geofence", "min_ned_m = [5.0, -4.0, -3.0]", "geofence", ""),
    ("daemon", "settle_s = nan", "daemon.settle_s", ""),
    ("daemon", "telemetry_hz = inf", "daemon.telemetry_hz", ""),
    ("daemon", "rpm_hz = 1e9", "daemon.rpm_hz", ""),
    ("control", "loop_hz = 1e9", "control.loop_hz", ""),
    ("control", "loop_hz = nan", "control.loop_hz", ""),
    ("control", 'yaw_gains = "paper"', "control.yaw_gains", ""),  # unstable at 100 Hz: run refuses it
    ("control", "hover_speed_rad_s = 1e6", "control.hover_speed_rad_s", ""),
    ("control", "yaw_gains_explicit = [1e308, 1.0, 1.0, 1.0, 1.0]", "control.yaw_gains_explicit", ""),
    ("control", "rotor_decel_rad_s2 = 3.0", "control.rotor_decel_rad_s2", ""),  # below the drag's own 6.9
    ("control", "stability_min_damping = nan", "control.stability_min_damping", ""),
    ("preflight", "mocap_max_latency_s = inf", "preflight.mocap_max_latency_s", ""),
    ("preflight", "max_overrun_fraction = nan", "preflight.max_overrun_fraction", ""),
    ("preflight", "rpm_max_age_s = 0.01", "preflight.rpm_max_age_s", ""),  # shorter than 2 RAW_RPM periods
    ("modes.rotor_spin_up", "timeout_s = inf", "modes.rotor_spin_up.timeout_s", ""),
    ("modes", "settle_s = 1e9", "modes.settle_s", ""),
    ("modes", "flip_tol_deg = nan", "modes.flip_tol_deg", ""),
    ("actuators.rotor_esc", "kill = nan", "actuators.rotor_esc.kill", ""),
    ("actuators.cb_tilt_left", "kill = inf", "actuators.cb_tilt_left", ""),
    ("px4", "heartbeat_loss_s = inf", "px4.heartbeat_loss_s", ""),
    ("px4", "origin_max_sends = 0", "px4.origin_max_sends", ""),
    ("physics", "mass_kg = 0", "physics.mass_kg", ""),
    ("physics", "i_body_z_kg_m2 = nan", "physics.i_body_z_kg_m2", ""),
    ("mocap", "lever_arm_frd_m = [1e308, 0.0, 0.0]", "mocap.lever_arm_frd_m", TIMING),
    ("mocap", "natnet_max_error_m = inf", "mocap.natnet_max_error_m", TIMING),
    ("mocap", "reacquire_samples = 1000000000", "mocap.reacquire_samples", TIMING),
    ("ground", "reply_timeout_s = inf", "ground.reply_timeout_s", GROUND),
    ("ground", "replay_window_s = 1e300", "ground.replay_window_s", GROUND),
]


def _with(section: str, assignment: str, base: str = BASE) -> str:
    """``base`` with ``assignment`` in ``[section]`` (replacing the key there, or adding the table)."""
    head = f"[{section}]"
    lines = base.splitlines()
    if head not in lines:
        return base + "\n" + head + "\n" + assignment + "\n"
    names = {a.split("=", 1)[0].strip() for a in assignment.splitlines()}
    out: list[str] = []
    current = ""
    for line in lines:
        if line.startswith("["):
            current = line
        elif current == head and line.split("=", 1)[0].strip() in names:
            continue
        out.append(line)
        if line == head:
            out.append(assignment)
    return "\n".join(out) + "\n"


def _check_text(tmp_path: Path, text: str, name: str = "c.toml") -> tuple[str, ...]:
    """The problems `spero-onboard check-config` prints for ``text`` (what the operator sees)."""
    path = tmp_path / name
    path.write_text(text)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["check-config", str(path)])
    problems = tuple(x[4:] for x in err.getvalue().splitlines() if x.startswith("  - "))
    assert (code == 0) == (not problems), (code, err.getvalue())
    return problems


def _parse_problems(text: str) -> list[str]:
    try:
        parse_config(tomllib.loads(text), "t")
    except ConfigError as exc:
        return exc.problems
    return []


def _still_accepted(section: str, assignment: str) -> bool:
    return not _parse_problems(_with(section, assignment))


def _cases() -> list[Any]:
    cases = []
    for section, assignment, key, owner in BAD_VALUES:
        marks = []
        if owner and _still_accepted(section, assignment):  # that section's own checker must refuse it
            marks.append(pytest.mark.xfail(strict=True, reason=f"{key} still accepted; {owner}"))
        cases.append(pytest.param(section, assignment, key, id=f"{section}.{assignment}", marks=marks))
    return cases


def test_the_table_has_the_issues_46_values() -> None:
    assert len(BAD_VALUES) == 46
    assert len({(s, a) for s, a, _, _ in BAD_VALUES}) == 46


def test_the_base_config_is_valid(tmp_path: Path) -> None:
    assert _check_text(tmp_path, BASE) == ()


@pytest.mark.parametrize(("section", "assignment", "key"), _cases())
def test_a_bad_value_is_refused_naming_its_key(tmp_path: Path, section: str, assignment: str, key: str) -> None:
    problems = _check_text(tmp_path, _with(section, assignment))
    assert problems, f"[{section}] {assignment} was accepted"
    named = [p for p in problems if f": {key}" in p]
    assert named, f"no problem names {key}: {problems}"


# --- every field, generically ----------------------------------------------------------------------------
_NOT_MINE = ("mocap", "ground")  # their owners check their own sections
_NAN_ALLOWED = {"actuators.cb_tilt_left.kill", "actuators.cb_tilt_right.kill", "actuators.cop_rail.kill"}


def _numeric_fields() -> list[tuple[str, Any, Any]]:
    """(TOML key path, type, default) of every number (or array of numbers) in every section but mocap/ground."""
    out: list[tuple[str, Any, Any]] = []

    def walk(cls: Any, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            tp = hints[f.name]
            opts = [a for a in typing.get_args(tp) if a is not type(None)]
            if typing.get_origin(tp) in (typing.Union, __import__("types").UnionType) and len(opts) == 1:
                tp = opts[0]
            key = prefix + f.name
            if dataclasses.is_dataclass(tp):
                if key not in _NOT_MINE:
                    walk(tp, key + ".")
            elif tp in (int, float) or (typing.get_origin(tp) is tuple and set(typing.get_args(tp)) <= {float, ...}):
                default = f.default if f.default is not dataclasses.MISSING else None
                out.append((key, tp, default))

    walk(Config, "")
    return out


def _toml(value: Any) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return str(value)


def _set(key: str, value: Any) -> str:
    section, _, name = key.rpartition(".")
    if not section:
        return BASE.replace("[mocap]", f"{name} = {_toml(value)}\n[mocap]", 1)
    return _with(section, f"{name} = {_toml(value)}")


FIELDS = _numeric_fields()


def test_the_walk_finds_every_section() -> None:
    sections = {k.split(".")[0] for k, _, _ in FIELDS}
    assert {"fc1", "fc2", "rc", "geofence", "preflight", "daemon", "control", "modes", "actuators", "px4",
            "physics"} <= sections  # fmt: skip
    assert len(FIELDS) > 170


@pytest.mark.parametrize(("key", "tp", "default"), FIELDS, ids=[k for k, _, _ in FIELDS])
def test_every_number_has_a_finite_bounded_range(key: str, tp: Any, default: Any) -> None:
    """Non-finite and absurd values of every field are refused with its key named (ints: +-10**12)."""
    if tp is int:
        bad: list[Any] = [10**12, -(10**12)]
    else:
        bad = [math.inf, -math.inf, 1e300, -1e300] + ([] if key in _NAN_ALLOWED else [math.nan])
    for value in bad:
        v = tuple(value for _ in default) if isinstance(default, tuple) and default else value
        if isinstance(default, tuple) and not default:
            v = (value,) * 5  # yaw_gains_explicit: five gains
        problems = _parse_problems(_set(key, v))
        assert problems, f"{key} = {_toml(v)} was accepted"
        assert any(key in p or key.rsplit(".", 1)[0] + ":" in p for p in problems), (key, v, problems)


# --- every problem at once ---------------------------------------------------------------------------------
TWELVE = """
vehicle = "spero one"
[mocap]
body = "SPERO"
[fc1]
url = "udpout:127.0.0.1:14561"
system_id = "one"
reconnect_s = nan
[fc2]
url = "udpout:127.0.0.1:14562"
system_id = 2
heartbeat_hz = 0.1
[rc]
kill_above_us = 99999
loss_timeout_s = "soon"
[control]
loop_hz = 1e9
yaw_gainz = "default"
[daemon]
settle_s = nan
[geofence]
max_ned_m = [4.0, 4.0, inf]
far_outside_action = "explode"
[physics]
mass_kg = -1
"""
TWELVE_KEYS = ["vehicle", "fc1.system_id", "fc1.reconnect_s", "fc2.heartbeat_hz", "rc.loss_timeout_s",
               "rc.kill_above_us", "control.yaw_gainz", "control.loop_hz", "daemon.settle_s",
               "geofence.far_outside_action", "geofence.max_ned_m", "physics.mass_kg"]  # fmt: skip


def test_check_config_reports_every_problem_of_a_file_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    problems = _check_text(tmp_path, TWELVE)
    for key in TWELVE_KEYS:
        assert any(f": {key}" in p for p in problems), (key, problems)
    assert len(problems) == 12, problems
    path = tmp_path / "twelve.toml"
    path.write_text(TWELVE)
    assert main(["check-config", str(path)]) == 2
    err = capsys.readouterr().err
    assert "12 problem(s)" in err


def test_a_wrong_type_does_not_hide_its_sections_other_problems(tmp_path: Path) -> None:
    text = _with("rc", 'loss_timeout_s = "soon"\nkill_above_us = 99999')
    problems = _check_text(tmp_path, text)
    assert any("rc.loss_timeout_s: expected a number" in p for p in problems)
    assert any("rc.kill_above_us: 99999" in p for p in problems)  # before: hidden until the type was fixed


# --- check-config and run agree ------------------------------------------------------------------------------
def _corpus() -> list[tuple[str, str]]:
    bad = [(f"bad-{i:02d}", _with(s, a)) for i, (s, a, _, owner) in enumerate(BAD_VALUES) if not owner]
    extra = [
        ("twelve", TWELVE),
        ("not-toml", "[mocap\n"),
        ("key-file", _with("fc1", 'signing_key_file = "/nonexistent/spero.key"')),
        ("params-file", _with("px4", 'fc2_params = "/nonexistent/fc2.params"')),
    ]
    return bad + extra


def test_check_config_and_run_agree_on_a_corpus(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """For every invalid file both commands exit 2 before anything opens and print the same problems."""
    for name, text in _corpus():
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        assert main(["check-config", str(path)]) == 2, name
        checked = capsys.readouterr().err
        assert main(["run", "--config", str(path)]) == 2, name  # refused before any connection opens
        ran = capsys.readouterr().err
        lines = [x for x in checked.splitlines() if x.startswith("  - ")]
        assert lines, (name, checked)
        assert lines == [x for x in ran.splitlines() if x.startswith("  - ")], name
    assert main(["check-config", str(ROOT / "examples" / "sim.toml")]) == 0
    onboard = rig_examples(tmp_path / "rig")[0]  # with the rig's TLS and key files made (docs/ground.md)
    assert main(["check-config", str(onboard)]) == 0


def test_a_udpin_link_needs_its_peer(tmp_path: Path) -> None:
    """udpin listens for anyone: the config names the board (or router) whose datagrams are read."""
    listening = _with("fc1", 'url = "udpin:0.0.0.0:14550"')
    assert any("fc1.peer: 'udpin:0.0.0.0:14550' listens for anyone" in p for p in _check_text(tmp_path, listening))
    assert _check_text(tmp_path, _with("fc1", 'url = "udpin:0.0.0.0:14550"\npeer = "192.168.1.21:14550"')) == ()
    assert _check_text(tmp_path, _with("fc1", 'url = "udpin:0.0.0.0:14550"\npeer = "192.168.1.21"')) == ()
    bad = _check_text(tmp_path, _with("fc1", 'url = "udpin:0.0.0.0:14550"\npeer = "192.168.1.21:99999"'))
    assert any("fc1.peer: '192.168.1.21:99999' must be" in p for p in bad)


def test_the_lockstep_clock_listens_on_loopback_only(tmp_path: Path) -> None:
    """Whoever sends to the lockstep port sets the daemon's clock: only the sim, on the same machine."""
    problems = _check_text(tmp_path, BASE + '\n[sim]\nlockstep = "0.0.0.0:45000"\n')
    assert any("sim.lockstep: '0.0.0.0:45000'" in p and "loopback only" in p for p in problems)
    assert _check_text(tmp_path, BASE + '\n[sim]\nlockstep = "127.0.0.1:45000"\n') == ()
