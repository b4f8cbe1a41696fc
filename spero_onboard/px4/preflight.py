"""The preflight parameter check (pure): a board's parameters against its file, and the fetch.

The daemon drives ``ParamFetch`` from its own pymavlink link (never a second MAVLink stack: MAVSDK
would answer TIMESYNC too, SPEC section 3): each tick it sends the ``PARAM_REQUEST_READ`` names
``due(now_s)`` returns, feeds every ``PARAM_VALUE`` to ``on_param_value``, and once ``done`` it calls
``check_params(expected, fetch.values)``. A report with ``arming_refused`` true blocks arming; its
``statustext_lines()`` go out as STATUSTEXT and its ``as_dict()`` as telemetry.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import Enum

from spero_onboard.px4.params import ParamSpec, ParamType, decode_param_value, values_equal

STATUSTEXT_MAX = 50  # MAVLink STATUSTEXT text is char[50]


@dataclass(frozen=True, slots=True)
class ParamMismatch:
    """One parameter whose board value differs from the file (``actual`` NaN = not read)."""

    name: str
    expected: float
    actual: float
    essential: bool
    why: str
    missing: bool = False

    def describe(self) -> str:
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

    @property
    def essential_wrong(self) -> tuple[ParamMismatch, ...]:
        return tuple(m for m in self.mismatches if m.essential)

    @property
    def arming_refused(self) -> bool:
        """True while any ESSENTIAL parameter is wrong or could not be read."""
        return bool(self.essential_wrong)

    @property
    def ok(self) -> bool:
        return not self.mismatches

    def summary(self) -> str:
        if self.ok:
            return f"FC{self.fc}: all {self.checked} parameters match"
        ess = len(self.essential_wrong)
        return f"FC{self.fc}: {len(self.mismatches)} of {self.checked} parameters differ ({ess} essential)"

    def statustext_lines(self) -> list[str]:
        """Short lines (<= 50 chars) for STATUSTEXT: one per mismatch, essential first."""
        ordered = sorted(self.mismatches, key=lambda m: (not m.essential, m.name))
        lines: list[str] = []
        if self.arming_refused:
            lines.append(f"FC{self.fc} params: ARMING REFUSED"[:STATUSTEXT_MAX])
        for m in ordered:
            tag = "!" if m.essential else "~"
            lines.append(f"FC{self.fc}{tag} {m.describe()}"[:STATUSTEXT_MAX])
        return lines

    def as_dict(self) -> dict[str, object]:
        return {
            "fc": self.fc,
            "checked": self.checked,
            "arming_refused": self.arming_refused,
            "mismatches": [
                {
                    "name": m.name,
                    "expected": m.expected,
                    "actual": None if m.missing else m.actual,
                    "essential": m.essential,
                    "why": m.why,
                }
                for m in self.mismatches
            ],
        }


def check_params(expected: Iterable[ParamSpec], actual: Mapping[str, float], fc: int = 0) -> ParamReport:
    """Name every parameter of ``expected`` whose ``actual`` (decoded) value differs or is absent."""
    specs = list(expected)
    mismatches: list[ParamMismatch] = []
    for spec in specs:
        if spec.name not in actual:
            mismatches.append(ParamMismatch(spec.name, spec.value, math.nan, spec.essential, spec.why, missing=True))
            continue
        value = float(actual[spec.name])
        if not values_equal(spec, value):
            mismatches.append(ParamMismatch(spec.name, spec.value, value, spec.essential, spec.why))
    return ParamReport(fc=fc, checked=len(specs), mismatches=tuple(mismatches))


class FetchState(Enum):
    RUNNING = "running"
    DONE = "done"
    TIMED_OUT = "timed_out"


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
    unknown_received: int = 0
    _pending: dict[str, _Pending] = field(default_factory=dict)
    _given_up: set[str] = field(default_factory=set)
    _started_s: float | None = None
    _timed_out: bool = False

    def start(self, now_s: float) -> None:
        """(Re)start: forget everything received (a reboot may have changed the board)."""
        self.values.clear()
        self._given_up.clear()
        self._pending = {n: _Pending() for n in self.names}
        self._started_s = now_s
        self._timed_out = False

    @property
    def state(self) -> FetchState:
        if self._started_s is None:
            return FetchState.RUNNING
        if not self._pending:
            return FetchState.TIMED_OUT if self._given_up else FetchState.DONE
        return FetchState.TIMED_OUT if self._timed_out else FetchState.RUNNING

    @property
    def missing(self) -> tuple[str, ...]:
        return tuple(n for n in self.names if n not in self.values)

    def due(self, now_s: float) -> list[str]:
        if self._started_s is None:
            self.start(now_s)
        assert self._started_s is not None
        if self.state is not FetchState.RUNNING:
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
