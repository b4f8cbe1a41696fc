"""systemd as it supervises the daemon, read from the shipped unit (systemd/spero-onboard.service).

``read_unit(path)`` parses the unit file (its own numbers, never a copy) into ``UnitSettings``;
``Supervisor`` is what systemd does with them, in simulated seconds (pure: time is passed in):

- ``Type=notify``: the start completes on ``READY=1``; ``TimeoutStartSec`` (systemd's default 90 s when the
  unit leaves it out) bounds the wait; a start that times out is killed and counts as a failure.
- ``WatchdogSec``: armed only once the start has completed (READY=1), then every ``WATCHDOG=1`` re-arms it;
  ``WATCHDOG=trigger`` fires it at once. On expiry systemd sends ``WatchdogSignal`` (SIGABRT), which kills a
  process whose loop is stuck but still running; the sim's hang stops the process (SIGSTOP), where an abort
  would stay pending, so the runner kills it (the effect of the abort on a stuck loop).
- ``Restart=always`` with ``RestartSec``: after the process ends, whatever its status, a new one is started
  that long later, unless its exit status is in ``RestartPreventExitStatus`` (the unit then stays failed).
- ``StartLimitBurst`` / ``StartLimitIntervalSec``: a start beyond ``burst`` starts within the interval is
  refused ("start request repeated too quickly") and the unit stays failed: systemd gave up.

``NotifyAccess=main``: only the main process's notifications count; the runner reads the sender's pid from
the socket's credentials (sim/world.py ``NotifySocket``).

``RestartBudget`` is what a restart costs while the sim charges it in simulated time (``outage="charged"``:
deterministic, for the suite) instead of pacing real time (the default of ``spero-onboard sim``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Final

#: The unit the sim supervises by default: the one the project ships.
UNIT_FILE = Path(__file__).resolve().parent.parent / "systemd" / "spero-onboard.service"
DEFAULT_TIMEOUT_START_S = 90.0  # systemd's DefaultTimeoutStartSec
DEFAULT_START_LIMIT_INTERVAL_S = 10.0  # systemd's DefaultStartLimitIntervalSec
DEFAULT_START_LIMIT_BURST = 5  # systemd's DefaultStartLimitBurst
DEFAULT_RESTART_S = 0.1  # systemd's RestartSec default (100 ms)

_UNITS_S = {
    "us": 1e-6, "usec": 1e-6, "ms": 1e-3, "msec": 1e-3, "s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0,
    "m": 60.0, "min": 60.0, "minute": 60.0, "minutes": 60.0, "h": 3600.0, "hr": 3600.0, "hour": 3600.0,
    "hours": 3600.0, "d": 86400.0, "day": 86400.0, "days": 86400.0,
}  # fmt: skip
_SPAN = re.compile(r"\s*([0-9]*\.?[0-9]+)\s*([a-z]*)")


def parse_timespan_s(text: str, key: str = "value") -> float | None:
    """systemd's time span ("2", "200ms", "1min 30s"; a bare number is seconds; "infinity" -> None).
    Raises ValueError naming the key for anything else."""
    t = text.strip().lower()
    if t in ("infinity", ""):
        return None
    pos, total = 0, 0.0
    while pos < len(t):
        m = _SPAN.match(t, pos)
        if m is None or (m.group(2) and m.group(2) not in _UNITS_S):
            raise ValueError(f"{key}={text!r}: not a systemd time span (e.g. 2, 200ms, 1min 30s)")
        total += float(m.group(1)) * _UNITS_S.get(m.group(2) or "s", 1.0)
        pos = m.end()
        while pos < len(t) and t[pos] == " ":
            pos += 1
    return total


@dataclass(frozen=True, slots=True)
class UnitSettings:
    path: str
    type: str
    notify_access: str
    restart: str
    restart_s: float
    watchdog_s: float | None  # None or 0: no watchdog
    timeout_start_s: float | None
    start_limit_burst: int
    start_limit_interval_s: float
    restart_prevent_exit_status: frozenset[int]


def read_unit(path: Path = UNIT_FILE) -> UnitSettings:
    """The settings of a systemd service unit that the supervisor models. Raises ValueError naming the key."""
    values: dict[str, str] = {}
    prevent: set[int] = set()
    section = ""
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        i += 1
        while line.endswith("\\") and i < len(lines):  # a continued line
            line = line[:-1] + " " + lines[i].strip()
            i += 1
        if not line or line[0] in "#;":
            continue
        if line.startswith("[") and line.endswith("]"):
            section = line[1:-1]
            continue
        key, sep, value = line.partition("=")
        if not sep:
            raise ValueError(f"{path}: line {i}: {line!r} is neither a section nor KEY=VALUE")
        key, value = key.strip(), value.strip()
        if section not in ("Unit", "Service"):
            continue
        if key == "RestartPreventExitStatus":
            if not value:
                prevent.clear()  # an empty assignment resets the list
            for word in value.split():
                if not word.isdigit():
                    raise ValueError(f"{path}: RestartPreventExitStatus={value!r}: only exit statuses are modelled")
                prevent.add(int(word))
            continue
        values[key] = value

    def span(key: str, default: float | None) -> float | None:
        return parse_timespan_s(values[key], key) if key in values else default

    burst = values.get("StartLimitBurst", str(DEFAULT_START_LIMIT_BURST))
    if not burst.isdigit():
        raise ValueError(f"{path}: StartLimitBurst={burst!r} must be a whole number")
    watchdog = span("WatchdogSec", None)
    return UnitSettings(
        path=str(path),
        type=values.get("Type", "simple"),
        notify_access=values.get("NotifyAccess", "none"),
        restart=values.get("Restart", "no"),
        restart_s=span("RestartSec", DEFAULT_RESTART_S) or 0.0,
        watchdog_s=watchdog if watchdog else None,
        timeout_start_s=span("TimeoutStartSec", DEFAULT_TIMEOUT_START_S),
        start_limit_burst=int(burst),
        start_limit_interval_s=span("StartLimitIntervalSec", DEFAULT_START_LIMIT_INTERVAL_S) or 0.0,
        restart_prevent_exit_status=frozenset(prevent),
    )


class UnitState(Enum):
    INACTIVE = "inactive"
    STARTING = "activating"  # exec'd, READY=1 not yet
    RUNNING = "active"
    AUTO_RESTART = "auto-restart"  # waiting RestartSec
    FAILED = "failed"  # systemd gave up (start limit hit, or an exit status that prevents restart)


class UnitStates:
    """``UnitState``'s members as plain class attributes: the runner asks the supervisor every tick (``due``,
    ``steady_until``, World._supervise), and on CPython 3.11 a member read off the enum class goes through the
    enum metaclass (~0.3 us against ~0.06 us). The very same objects (tests/unit/test_sim_supervisor.py)."""

    INACTIVE: Final = UnitState.INACTIVE
    STARTING: Final = UnitState.STARTING
    RUNNING: Final = UnitState.RUNNING
    AUTO_RESTART: Final = UnitState.AUTO_RESTART
    FAILED: Final = UnitState.FAILED


@dataclass(frozen=True, slots=True)
class RestartBudget:
    """What one restart costs, charged in simulated time when the sim does not pace the outage in real time.

    Per phase of the new daemon's start before its first tick, measured on this project's 2-core x86 machine
    (AMD EPYC, virtualised) on 2026-12-17: ``python -c pass`` 0.06-0.10 s, ``python -X importtime`` of the
    daemon's modules 0.76 s, and the whole start end to end 1.86 s (the paced daemon-crash scenario at load
    1.5: 2.26 s without control, less RestartSec and the settle); config and links are estimates and the rest
    of that end-to-end figure is charged as ``rest_s``. Since the sim writes the stability check's pass before
    exec (docs/performance.md, "Start-up budget") a restart here is faster: the paced daemon-crash scenario at
    0a76533 had 0.52 s without control, RestartSec 0.2 s included (docs/sim-results.md). The budget keeps the
    older, slower figure on purpose, as a stand-in for a slower machine: a Pi 4 is slower still (the restart
    bench's estimate, x5-8); replace these with the restart bench's figure on the target. The daemon's own
    settle (``[daemon] settle_s``) is not charged here: it runs in simulated time once the daemon ticks."""

    interpreter_s: float = 0.08  # the Python interpreter's start
    imports_s: float = 0.76  # importing spero_onboard's daemon modules (pymavlink, zenoh, numpy)
    config_s: float = 0.05  # reading and validating the config, the stability check (estimate)
    links_s: float = 0.05  # opening both FC links and the mocap socket (estimate)
    rest_s: float = 0.92  # the rest of the measured 1.86 s to the first answered tick (build_core, logs, lockstep)

    @property
    def total_s(self) -> float:
        return self.interpreter_s + self.imports_s + self.config_s + self.links_s + self.rest_s

    def phases(self) -> dict[str, float]:
        return {
            "interpreter_s": self.interpreter_s,
            "imports_s": self.imports_s,
            "config_s": self.config_s,
            "links_s": self.links_s,
            "rest_s": self.rest_s,
        }


@dataclass
class Supervisor:
    """systemd's handling of the unit over one flight; the runner calls it with simulated time."""

    unit: UnitSettings
    state: UnitState = UnitState.INACTIVE
    starts: list[float] = field(default_factory=list)
    events: list[tuple[float, str]] = field(default_factory=list)
    gave_up: str | None = None
    watchdog_kills: int = 0
    start_timeouts: int = 0
    _restart_at: float | None = None
    _start_deadline: float | None = None
    _watchdog_deadline: float | None = None

    def request_start(self, t: float) -> bool:
        """A start (the first, or a restart that is due). False when the start limit refuses it."""
        u = self.unit
        recent = [s for s in self.starts if t - s < u.start_limit_interval_s]
        if u.start_limit_interval_s > 0.0 and u.start_limit_burst > 0 and len(recent) >= u.start_limit_burst:
            self._give_up(
                t,
                f"start request repeated too quickly: {len(recent)} starts within "
                f"{u.start_limit_interval_s:g} s (StartLimitBurst={u.start_limit_burst}): systemd gave up",
            )
            return False
        self.starts.append(t)
        self._restart_at = None
        self._watchdog_deadline = None
        if u.type == "notify":
            self.state = UnitStates.STARTING
            self._start_deadline = None if u.timeout_start_s is None else t + u.timeout_start_s
        else:
            self.state = UnitStates.RUNNING
        return True

    def on_notify(self, t: float, fields: dict[str, str]) -> None:
        """A notification from the main process (the runner has checked the sender)."""
        if self.state is UnitStates.STARTING and fields.get("READY") == "1":
            self.state = UnitStates.RUNNING
            self._start_deadline = None
            self.events.append((t, "READY=1: started; watchdog armed" if self.unit.watchdog_s else "READY=1"))
            if self.unit.watchdog_s:
                self._watchdog_deadline = t + self.unit.watchdog_s
        if self.state is UnitStates.RUNNING and self.unit.watchdog_s:
            w = fields.get("WATCHDOG")
            if w == "1":
                self._watchdog_deadline = t + self.unit.watchdog_s
            elif w == "trigger":
                self._watchdog_deadline = t

    def on_exit(self, t: float, status: int) -> None:
        """The main process ended (``status``: its exit code, or -signal)."""
        if self.state in (UnitStates.FAILED, UnitStates.INACTIVE):
            return
        self._watchdog_deadline = None
        self._start_deadline = None
        if status in self.unit.restart_prevent_exit_status:
            self._give_up(t, f"exited with status {status}: RestartPreventExitStatus, not restarted")
            return
        if self.unit.restart != "always":
            self._give_up(t, f"exited with status {status}; Restart={self.unit.restart} does not restart it")
            return
        self.state = UnitStates.AUTO_RESTART
        self._restart_at = t + self.unit.restart_s
        self.events.append((t, f"exited ({_status(status)}): restart in {self.unit.restart_s:g} s (Restart=always)"))

    def steady_until(self, t: float) -> bool:
        """Whether systemd leaves the unit alone through ``t``: running, and no watchdog timeout by then (pure; the
        notifications still to come only postpone it). The runner hands the daemon an arrival early only then."""
        if self.state is not UnitStates.RUNNING:
            return False
        return self._watchdog_deadline is None or t < self._watchdog_deadline

    def due(self, t: float) -> str | None:
        """What systemd does now: "kill-watchdog", "kill-start-timeout", "start", or None."""
        if self.state is UnitStates.RUNNING and self._watchdog_deadline is not None and t >= self._watchdog_deadline:
            self._watchdog_deadline = None
            self.watchdog_kills += 1
            self.events.append((t, f"watchdog timeout ({self.unit.watchdog_s:g} s without WATCHDOG=1): killed"))
            return "kill-watchdog"
        if self.state is UnitStates.STARTING and self._start_deadline is not None and t >= self._start_deadline:
            self._start_deadline = None
            self.start_timeouts += 1
            self.events.append((t, f"no READY=1 within TimeoutStartSec={self.unit.timeout_start_s:g} s: killed"))
            return "kill-start-timeout"
        if self.state is UnitStates.AUTO_RESTART and self._restart_at is not None and t >= self._restart_at - 1e-9:
            return "start"
        return None

    @property
    def restarts(self) -> int:
        return max(0, len(self.starts) - 1)

    def _give_up(self, t: float, why: str) -> None:
        self.state = UnitStates.FAILED
        self.gave_up = why
        self._restart_at = None
        self.events.append((t, why))

    def summary(self) -> dict[str, object]:
        return {
            "unit": self.unit.path,
            "restarts": self.restarts,
            "watchdog_kills": self.watchdog_kills,
            "start_timeouts": self.start_timeouts,
            "gave_up": self.gave_up,
            "state": self.state.value,
            "events": [[round(t, 3), text] for t, text in self.events],
        }


def _status(status: int) -> str:
    return f"signal {-status}" if status < 0 else f"status {status}"
