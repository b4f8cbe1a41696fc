"""The go/no-go preflight (SPEC section 10), orchestrated over the daemon's own links (pure; time passed in).

Checks, in order, each failure named: both links up; the essential PX4 parameters right on both boards
(read with PARAM_REQUEST_READ over the daemon's link through px4's ``ParamFetch`` — never a second
MAVLink stack on the link — and compared with ``check_params``); mocap healthy with its rate and
latency; fresh RAW_RPM from FC1; fresh EXTENDED_SYS_STATE from FC2 (landed known); both batteries above
their limits; loop timing healthy. The result is
``ModeInputs.preflight_ok`` / ``preflight_reason`` (all failures joined with "; ").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from spero_onboard.config.schema import PreflightConfig
from spero_onboard.core.frozen import fast_init
from spero_onboard.core.messages import Event
from spero_onboard.links.session import FcSession
from spero_onboard.px4.board import BoardIdentity, identity_from, kind_of
from spero_onboard.px4.params import ParamSpec
from spero_onboard.px4.preflight import FetchStates, ParamFetch, ParamReport, check_params
from spero_onboard.relay.messages import MocapHealth

MSG_ID_AUTOPILOT_VERSION = 148
IDENTITY_REQUEST_INTERVAL_NS = 1_000_000_000


@fast_init  # built every tick (Daemon._one_tick)
@dataclass(frozen=True, slots=True)
class LoopHealth:
    ticks: int = 0
    overruns: int = 0  # ticks that took longer than the period
    late_ticks: int = 0  # ticks started more than one period late
    recent_overrun_fraction: float = 0.0


@fast_init
@dataclass(frozen=True, slots=True)
class PreflightResult:
    ok: bool
    reason: str  # "" when ok; every failure named, "; "-joined
    failures: tuple[str, ...] = ()


@dataclass(slots=True)
class _BoardParams:
    fc: int
    specs: tuple[ParamSpec, ...]
    fetch: ParamFetch
    report: ParamReport | None = None
    reboots_seen: int = 0
    started: bool = False
    reported: bool = False
    identity: BoardIdentity | None = None  # AUTOPILOT_VERSION: SITL or a real board (board-only names)
    last_identity_request_ns: int | None = None


@dataclass(slots=True)
class Preflight:
    cfg: PreflightConfig
    fc1_specs: Sequence[ParamSpec]
    fc2_specs: Sequence[ParamSpec]
    param_interval_s: float = 0.5
    param_retries: int = 5
    boards: dict[str, _BoardParams] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name, fc, specs in (("fc1", 1, self.fc1_specs), ("fc2", 2, self.fc2_specs)):
            names = tuple(s.name for s in specs)
            fetch = ParamFetch(
                names, interval_s=self.param_interval_s, retries=self.param_retries, timeout_s=self.cfg.param_timeout_s
            )
            self.boards[name] = _BoardParams(fc, tuple(specs), fetch)

    # --- parameter fetch over the links ---------------------------------------------------------
    def service(self, session: FcSession, now_ns: int) -> None:
        """Start/restart the fetch when the link is up (and after a reboot); send the due requests."""
        if not self.cfg.require_params:
            return
        board = self.boards[session.name]
        if not board.fetch.names:
            return
        if board.reported and board.identity is not None and session.telemetry.reboots == board.reboots_seen:
            # settled (every tick once the parameters are judged): the steps below would do nothing. ``reported``
            # means a report was made, so the fetch had left RUNNING, which only ``fetch.start`` undoes (below, on
            # a reboot: ruled out here); ``identity`` never returns to None; so no restart, no identity request,
            # ``fetch.due`` gives [] and the report stands. A new AUTOPILOT_VERSION clears ``reported`` (on_message).
            # tests/unit/test_app_preflight_fast.py checks it against the full path.
            return
        now_s = now_ns / 1e9
        if not session.link_up(now_ns):
            return
        reboots = session.telemetry.reboots
        if not board.started or reboots != board.reboots_seen:
            board.fetch.start(now_s)
            board.started = True
            board.reboots_seen = reboots
            board.report = None
            board.reported = False
        last = board.last_identity_request_ns
        if board.identity is None and (last is None or now_ns - last >= IDENTITY_REQUEST_INTERVAL_NS):
            session.request_message(MSG_ID_AUTOPILOT_VERSION, now_ns)
            board.last_identity_request_ns = now_ns
        for name in board.fetch.due(now_s):
            session.request_param(name, now_ns)
        if board.fetch.state is not FetchStates.RUNNING and board.report is None:
            f = board.fetch
            board.report = check_params(
                board.specs, f.values, board.fc, board=kind_of(board.identity), unknown=f.unknown
            )
        if board.report is not None and not board.reported:
            board.reported = True
            if board.report.ok:
                self.events.append(Event("info", board.report.summary()))
            for line in board.report.statustext_lines():
                self.events.append(Event("warning", line))

    def on_message(self, link: str, msg: Any) -> None:
        """PARAM_VALUE, PARAM_ERROR (PX4 main's answer for a name it lacks) and AUTOPILOT_VERSION."""
        kind = msg.get_type()
        board = self.boards[link]
        if kind == "AUTOPILOT_VERSION":
            identity = identity_from(msg)
            if identity != board.identity:
                board.identity = identity
                self.events.append(Event("info", f"{link}: {identity.describe()}"))
                board.report, board.reported = None, False  # judged again for this board
            return
        if kind not in ("PARAM_VALUE", "PARAM_ERROR"):
            return
        name = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) else str(msg.param_id)
        if kind == "PARAM_ERROR":
            board.fetch.on_param_error(name, int(msg.error))
        else:
            board.fetch.on_param_value(name, float(msg.param_value), int(msg.param_type))

    def drain_events(self) -> list[Event]:
        ev, self.events = self.events, []
        return ev

    # --- the verdict ------------------------------------------------------------------------------
    def evaluate(
        self,
        now_ns: int,
        *,
        fc1: FcSession,
        fc2: FcSession,
        mocap: MocapHealth,
        loop: LoopHealth,
    ) -> PreflightResult:
        cfg = self.cfg
        failures: list[str] = []
        for s in (fc1, fc2):
            if not s.link_up(now_ns):
                failures.append(f"{s.name} link down (no HEARTBEAT from system {s.system_id})")
        if cfg.require_params:
            for name, board in self.boards.items():
                if not board.fetch.names:
                    continue
                if board.report is None:
                    missing = len(board.fetch.missing)
                    failures.append(f"{name} parameters not read yet ({missing} of {len(board.fetch.names)} missing)")
                elif board.report.arming_refused:
                    wrong = ", ".join(m.describe() for m in board.report.errors[:4])
                    failures.append(f"{name} parameters wrong: {wrong}")
        if not mocap.healthy:
            failures.append(f"mocap unhealthy (newest pose {mocap.age_s:.2f} s old)")
        else:
            if mocap.rate_hz < cfg.mocap_min_rate_hz:
                failures.append(f"mocap rate {mocap.rate_hz:.0f} Hz below {cfg.mocap_min_rate_hz:.0f} Hz")
            if mocap.age_s > cfg.mocap_max_latency_s:
                failures.append(
                    f"mocap latency {mocap.age_s * 1e3:.0f} ms above {cfg.mocap_max_latency_s * 1e3:.0f} ms"
                )
        if fc1.telemetry.rpm_rad_s(0, now_ns, cfg.rpm_max_age_s) is None:
            failures.append(f"RAW_RPM from fc1 stale (older than {cfg.rpm_max_age_s} s)")
        if fc2.telemetry.landed(now_ns, cfg.ext_state_max_age_s) is None:
            age = cfg.ext_state_max_age_s
            failures.append(f"EXTENDED_SYS_STATE from fc2 stale (older than {age} s): landed unknown")
        for s, limit in ((fc1, cfg.fc1_min_battery_v), (fc2, cfg.fc2_min_battery_v)):
            b = s.telemetry.battery
            if b is None or math.isnan(b.voltage_v):
                failures.append(f"{s.name} battery voltage unknown")
            elif b.voltage_v < limit:
                failures.append(f"{s.name} battery {b.voltage_v:.2f} V below {limit:.2f} V")
        if loop.recent_overrun_fraction > cfg.max_overrun_fraction:
            share, limit = loop.recent_overrun_fraction, cfg.max_overrun_fraction
            failures.append(f"loop overruns {share:.0%} of recent ticks (limit {limit:.0%})")
        return PreflightResult(not failures, "; ".join(failures), tuple(failures))
