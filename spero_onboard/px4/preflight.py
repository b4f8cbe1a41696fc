"""The preflight parameter check (pure): a board's parameters against its file, and the fetch.

The daemon drives ``ParamFetch`` from its own pymavlink link (never a second MAVLink stack: MAVSDK
would answer TIMESYNC too, SPEC section 3): each tick it sends the ``PARAM_REQUEST_READ`` names
``due(now_s)`` returns, feeds every ``PARAM_VALUE`` to ``on_param_value`` (and every ``PARAM_ERROR``
to ``on_param_error``), and once ``done`` it calls ``check_params(expected, fetch.values, ...)``. A
report with ``arming_refused`` true blocks arming; its ``statustext_lines()`` go out as STATUSTEXT and
its ``as_dict()`` as telemetry.

What PX4 answers for a name it does not have: PX4 main since Oct 2025 (PX4-Autopilot#25699, after the
v1.17 branch) sends PARAM_ERROR (#345) with MAV_PARAM_ERROR_DOES_NOT_EXIST and logs ``Unknown param
name: NAME``; v1.15/v1.16 send nothing at all (``send_param`` returns silently). So a name is
"unknown" on a PARAM_ERROR and "not read" when its retries run out; both are errors (a misspelt name
in the file is a parameter nobody set), except a board-only name (serial ports, PWM ranges:
``metadata.board_only``) on a board that has none, a SITL (``board.BoardKind``): that one is listed as
not applicable. ``SYS_AUTOSTART`` on a SITL is judged by the SITL airframe of the same kind.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import Enum
from typing import Final

from spero_onboard.px4.board import BoardKind, airframe_matches
from spero_onboard.px4.metadata import board_only
from spero_onboard.px4.params import ParamSpec, ParamType, decode_param_value, values_equal

STATUSTEXT_MAX = 50  # MAVLink STATUSTEXT text is char[50]
MAV_PARAM_ERROR_DOES_NOT_EXIST = 1


class ParamStatus(Enum):
    DIFFERS = "DIFFERS"
    NOT_READ = "NOT READ"  # no answer after every retry (PX4 <= v1.16 answers an unknown name with nothing)
    UNKNOWN = "UNKNOWN"  # the board answered PARAM_ERROR DOES_NOT_EXIST
    REBOOT_NEEDED = "SET, REBOOT NEEDED"  # the value is set but PX4 applies it only at boot


@dataclass(frozen=True, slots=True)
class ParamMismatch:
    """One parameter whose board value differs from the file (``actual`` NaN = not read)."""

    name: str
    expected: float
    actual: float
    essential: bool
    why: str
    missing: bool = False
    status: ParamStatus = ParamStatus.DIFFERS

    @property
    def is_error(self) -> bool:
        """Refuses arming: an essential parameter wrong, or any name the board does not answer for."""
        return self.essential or self.status in (ParamStatus.NOT_READ, ParamStatus.UNKNOWN)

    def describe(self) -> str:
        if self.status is ParamStatus.UNKNOWN:
            return f"{self.name} unknown to the board"
        if self.status is ParamStatus.REBOOT_NEEDED:
            return f"{self.name}={_num(self.actual)} set, reboot needed"
        got = "not read" if self.missing else _num(self.actual)
        return f"{self.name}={got} want {_num(self.expected)}"


def _num(value: float) -> str:
    if math.isfinite(value) and value == int(value):
        return str(int(value))
    return f"{value:.6g}"


@dataclass(frozen=True, slots=True)
class ParamReport:
    """The outcome of one board's check."""

    fc: int
    checked: int
    mismatches: tuple[ParamMismatch, ...]
    board: BoardKind = BoardKind.UNKNOWN
    not_applicable: tuple[str, ...] = ()  # board-only names a SITL does not have (not errors)

    @property
    def essential_wrong(self) -> tuple[ParamMismatch, ...]:
        return tuple(m for m in self.mismatches if m.essential)

    @property
    def errors(self) -> tuple[ParamMismatch, ...]:
        """What refuses arming: essential parameters wrong or unread, and names the board does not have."""
        return tuple(m for m in self.mismatches if m.is_error)

    @property
    def reboot_needed(self) -> tuple[str, ...]:
        """Names set but not yet in force (PX4 applies them at the next boot)."""
        return tuple(m.name for m in self.mismatches if m.status is ParamStatus.REBOOT_NEEDED)

    @property
    def arming_refused(self) -> bool:
        """True while any ESSENTIAL parameter is wrong or could not be read, or any name is unknown."""
        return bool(self.errors)

    @property
    def ok(self) -> bool:
        return not self.mismatches

    def summary(self) -> str:
        if self.ok:
            return f"FC{self.fc}: all {self.checked} parameters match"
        ess = len(self.essential_wrong)
        text = f"FC{self.fc}: {len(self.mismatches)} of {self.checked} parameters differ ({ess} essential)"
        unanswered = len([m for m in self.mismatches if m.status in (ParamStatus.NOT_READ, ParamStatus.UNKNOWN)])
        return text + (f", {unanswered} unknown or unread" if unanswered else "")

    def statustext_lines(self) -> list[str]:
        """Short lines (<= 50 chars) for STATUSTEXT: one per mismatch, essential first."""
        ordered = sorted(self.mismatches, key=lambda m: (not m.is_error, not m.essential, m.name))
        lines: list[str] = []
        if self.arming_refused:
            lines.append(f"FC{self.fc} params: ARMING REFUSED"[:STATUSTEXT_MAX])
        for m in ordered:
            tag = "!" if m.is_error else "~"
            lines.append(f"FC{self.fc}{tag} {m.describe()}"[:STATUSTEXT_MAX])
        return lines

    def as_dict(self) -> dict[str, object]:
        return {
            "fc": self.fc,
            "checked": self.checked,
            "arming_refused": self.arming_refused,
            "board": self.board.value,
            "not_applicable": list(self.not_applicable),
            "mismatches": [
                {
                    "name": m.name,
                    "expected": m.expected,
                    "actual": None if m.missing else m.actual,
                    "essential": m.essential,
                    "status": m.status.value,
                    "error": m.is_error,
                    "why": m.why,
                }
                for m in self.mismatches
            ],
        }


def check_params(
    expected: Iterable[ParamSpec],
    actual: Mapping[str, float],
    fc: int = 0,
    *,
    board: BoardKind = BoardKind.UNKNOWN,
    unknown: Iterable[str] = (),
    reboot_pending: Iterable[str] = (),
) -> ParamReport:
    """Name every parameter of ``expected`` whose ``actual`` (decoded) value differs or is absent.

    ``unknown``: names the board answered PARAM_ERROR DOES_NOT_EXIST for; ``board``: what the board is
    (a SITL lacks the board-only names); ``reboot_pending``: names known to be set since the board's last
    boot while PX4 applies them only at boot (their value matches, yet they do not act yet)."""
    specs = list(expected)
    unknown_set, pending = set(unknown), set(reboot_pending)
    mismatches: list[ParamMismatch] = []
    not_applicable: list[str] = []
    for spec in specs:
        if spec.name not in actual:
            if board_only(spec.name) and not board.has_board_only_params:
                not_applicable.append(spec.name)
                continue
            status = ParamStatus.UNKNOWN if spec.name in unknown_set else ParamStatus.NOT_READ
            mismatches.append(
                ParamMismatch(spec.name, spec.value, math.nan, spec.essential, spec.why, missing=True, status=status)
            )
            continue
        value = float(actual[spec.name])
        if spec.name == "SYS_AUTOSTART":
            same = airframe_matches(spec.value, value, board)
        else:
            same = values_equal(spec, value)
        if not same:
            mismatches.append(ParamMismatch(spec.name, spec.value, value, spec.essential, spec.why))
        elif spec.name in pending:
            mismatches.append(
                ParamMismatch(spec.name, spec.value, value, spec.essential, spec.why, status=ParamStatus.REBOOT_NEEDED)
            )
    return ParamReport(fc, len(specs), tuple(mismatches), board, tuple(not_applicable))


class FetchState(Enum):
    RUNNING = "running"
    DONE = "done"
    TIMED_OUT = "timed_out"


class FetchStates:
    """``FetchState``'s members as plain class attributes (``state`` and ``due`` run twice a tick: on CPython 3.11
    ``FetchState.RUNNING`` goes through the enum metaclass's ``__getattr__`` hook, ~0.15 us). The same objects."""

    RUNNING: Final = FetchState.RUNNING
    DONE: Final = FetchState.DONE
    TIMED_OUT: Final = FetchState.TIMED_OUT


@dataclass(slots=True)
class _Pending:
    requests: int = 0
    last_request_s: float = -math.inf


@dataclass(slots=True)
class ParamFetch:
    """Reads a set of parameters by name with PARAM_REQUEST_READ, with retries. Time is passed in.

    ``due(now_s)`` returns the names to request now (at most ``per_tick`` of them, each no more often
    than ``interval_s``, each at most ``retries`` times). A name still unanswered after its last retry's
    interval is given up: ``state`` becomes TIMED_OUT once every name is answered or given up and at
    least one was given up, or when ``timeout_s`` passes since ``start``. ``values`` holds the decoded
    values received (INT32 parameters are byte-wise encoded by PX4; ``on_param_value`` decodes them).
    """

    names: tuple[str, ...]
    interval_s: float = 0.5
    retries: int = 5
    timeout_s: float = 15.0
    per_tick: int = 8
    values: dict[str, float] = field(default_factory=dict)
    unknown: set[str] = field(default_factory=set)  # names answered with PARAM_ERROR DOES_NOT_EXIST
    unknown_received: int = 0
    _pending: dict[str, _Pending] = field(default_factory=dict)
    _given_up: set[str] = field(default_factory=set)
    _started_s: float | None = None
    _timed_out: bool = False

    def start(self, now_s: float) -> None:
        """(Re)start: forget everything received (a reboot may have changed the board)."""
        self.values.clear()
        self.unknown.clear()
        self._given_up.clear()
        self._pending = {n: _Pending() for n in self.names}
        self._started_s = now_s
        self._timed_out = False

    @property
    def state(self) -> FetchState:
        if self._started_s is None:
            return FetchStates.RUNNING
        if not self._pending:
            return FetchStates.TIMED_OUT if self._given_up else FetchStates.DONE
        return FetchStates.TIMED_OUT if self._timed_out else FetchStates.RUNNING

    @property
    def missing(self) -> tuple[str, ...]:
        return tuple(n for n in self.names if n not in self.values)

    def on_param_error(self, name: str, error: int) -> bool:
        """A PARAM_ERROR arrived (PX4 main: MAV_PARAM_ERROR_DOES_NOT_EXIST = 1 for a name it lacks).
        Returns True when it was about one of ours; the name is then answered (unknown), not retried."""
        name = name.rstrip("\x00")
        if name not in self.names or name in self.values:
            return False
        if error == MAV_PARAM_ERROR_DOES_NOT_EXIST:
            self.unknown.add(name)
            self._pending.pop(name, None)
            self._given_up.discard(name)
        return True

    def due(self, now_s: float) -> list[str]:
        if self._started_s is None:
            self.start(now_s)
        assert self._started_s is not None
        if self.state is not FetchStates.RUNNING:
            return []
        if now_s - self._started_s >= self.timeout_s:
            self._timed_out = True
            return []
        out: list[str] = []
        for name in list(self._pending):
            p = self._pending[name]
            if now_s - p.last_request_s < self.interval_s:
                continue
            if p.requests >= self.retries:
                del self._pending[name]
                self._given_up.add(name)
                continue
            if len(out) < self.per_tick:
                out.append(name)
                p.requests += 1
                p.last_request_s = now_s
        return out

    def on_param_value(self, name: str, raw_value: float, param_type: int) -> bool:
        """A PARAM_VALUE arrived. Returns True when it was one of ours."""
        name = name.rstrip("\x00")
        if name not in self.names:
            self.unknown_received += 1
            return False
        try:
            value = decode_param_value(raw_value, ParamType(param_type))
        except ValueError:
            value = raw_value  # a type PX4 does not use: take the float as it is
        self.values[name] = value
        self._pending.pop(name, None)
        self._given_up.discard(name)
        return True
