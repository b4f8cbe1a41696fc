"""The sim's supervisor is systemd as the shipped unit configures it: read from the unit file (change the file,
the supervisor changes), the watchdog armed only after READY=1, RestartSec, the start limit, and
RestartPreventExitStatus."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim.supervisor import UNIT_FILE, Supervisor, UnitState, UnitStates, parse_timespan_s, read_unit

pytestmark = pytest.mark.unit


def _unit(tmp_path: Path, **changes: str) -> Path:
    text = UNIT_FILE.read_text()
    lines = []
    for line in text.splitlines():
        key = line.split("=", 1)[0]
        lines.append(f"{key}={changes.pop(key)}" if key in changes else line)
    path = tmp_path / "unit.service"
    path.write_text("\n".join(lines) + "\n")
    assert not changes, f"keys not in the shipped unit: {changes}"
    return path


def test_the_shipped_unit_is_read_not_copied(tmp_path: Path) -> None:
    shipped = read_unit()
    assert (shipped.type, shipped.restart, shipped.notify_access) == ("notify", "always", "main")
    assert shipped.watchdog_s == 2.0
    assert shipped.restart_s == 0.2
    assert (shipped.start_limit_burst, shipped.start_limit_interval_s) == (10, 60.0)
    assert shipped.restart_prevent_exit_status == frozenset({2})
    other = read_unit(_unit(tmp_path, WatchdogSec="5s", RestartSec="750ms", StartLimitBurst="3"))
    assert (other.watchdog_s, other.restart_s, other.start_limit_burst) == (5.0, 0.75, 3)


@pytest.mark.parametrize(("text", "seconds"), [("2", 2.0), ("200ms", 0.2), ("1min 30s", 90.0), ("infinity", None)])
def test_time_spans_as_systemd_writes_them(text: str, seconds: float | None) -> None:
    assert parse_timespan_s(text) == seconds


def test_a_bad_time_span_names_its_key() -> None:
    with pytest.raises(ValueError, match="WatchdogSec"):
        parse_timespan_s("two seconds", "WatchdogSec")


def test_watchdog_is_armed_only_after_ready() -> None:
    sup = Supervisor(read_unit())
    assert sup.request_start(0.0)
    assert sup.state is UnitState.STARTING
    assert sup.due(30.0) is None  # no READY yet: no watchdog (only TimeoutStartSec, 90 s)
    sup.on_notify(30.0, {"READY": "1"})
    assert sup.state is UnitState.RUNNING
    sup.on_notify(31.0, {"WATCHDOG": "1"})
    assert sup.due(32.9) is None
    assert sup.due(33.0) == "kill-watchdog"  # 2 s after the last WATCHDOG=1


def test_no_ready_within_timeout_start_is_killed() -> None:
    sup = Supervisor(read_unit())
    sup.request_start(0.0)
    assert sup.due(89.9) is None
    assert sup.due(90.0) == "kill-start-timeout"


def test_restart_after_restart_sec() -> None:
    sup = Supervisor(read_unit())
    sup.request_start(0.0)
    sup.on_notify(0.3, {"READY": "1"})
    sup.on_exit(10.0, -9)
    assert sup.state is UnitState.AUTO_RESTART
    assert sup.due(10.1) is None
    assert sup.due(10.2) == "start"
    assert sup.request_start(10.2)
    assert sup.restarts == 1


def test_exit_status_2_is_not_restarted() -> None:
    sup = Supervisor(read_unit())
    sup.request_start(0.0)
    sup.on_exit(1.0, 2)
    assert sup.state is UnitState.FAILED
    assert "RestartPreventExitStatus" in (sup.gave_up or "")
    assert sup.due(5.0) is None


def test_a_restart_storm_hits_the_start_limit_and_systemd_gives_up() -> None:
    sup = Supervisor(read_unit())  # StartLimitBurst=10 within StartLimitIntervalSec=60
    t = 0.0
    assert sup.request_start(t)
    for _ in range(9):
        sup.on_exit(t + 0.5, -9)
        t = t + 0.5 + 0.2
        assert sup.due(t) == "start"
        assert sup.request_start(t)
    sup.on_exit(t + 0.5, -9)
    assert sup.due(t + 0.7) == "start"
    assert not sup.request_start(t + 0.7)  # the 11th start within 60 s
    assert sup.state is UnitState.FAILED
    assert "repeated too quickly" in (sup.gave_up or "")


def test_unit_states_holds_every_member_by_identity() -> None:
    """``UnitStates`` (the per-tick spelling) is ``UnitState``'s members, the very objects (``is`` compares)."""
    held = {k: v for k, v in vars(UnitStates).items() if not k.startswith("_")}
    assert set(held) == set(UnitState.__members__)
    for name, member in UnitState.__members__.items():
        assert held[name] is member, name
