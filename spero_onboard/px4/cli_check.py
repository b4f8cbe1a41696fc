"""``spero-onboard px4 check``: the preflight parameter and origin checks against the boards, by hand.

An outside tool (run it while the daemon is stopped): it opens its own pymavlink connection to each
board as a ground station (system 255), reads the parameters of the board's file with
PARAM_REQUEST_READ (the same ``ParamFetch`` and ``check_params`` the daemon uses), asks for the board's
GPS_GLOBAL_ORIGIN, notes whether LOCAL_POSITION_NED arrives (the EKF navigates), and prints a table.
Exit 0 when every essential parameter of every board is right, 1 otherwise (a board that does not
answer counts as wrong), 2 on a bad config.

``BoardProbe`` is the pymavlink glue, driven with the time passed in, so the integration tests run it
in lockstep against the emulated boards.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

from spero_onboard.config.loader import parse_into
from spero_onboard.errors import ConfigError
from spero_onboard.px4.config import Px4Config
from spero_onboard.px4.params import ParamSpec, load_params
from spero_onboard.px4.preflight import FetchState, ParamFetch, ParamReport, check_params

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER
AUTOPILOT_COMPONENT_ID = 1
MAV_CMD_REQUEST_MESSAGE = 512
MSG_ID_GPS_GLOBAL_ORIGIN = 49
ORIGIN_REQUEST_INTERVAL_S = 1.0
LOCAL_POSITION_FRESH_S = 0.5


@dataclass(frozen=True, slots=True)
class OriginSeen:
    latitude_deg: float
    longitude_deg: float
    altitude_m: float


class BoardProbe:
    """Reads one board's parameters and origin over a pymavlink connection. Call ``pump(now_s)`` often."""

    def __init__(self, conn: Any, fc: int, target_system: int, expected: list[ParamSpec], cfg: Px4Config) -> None:
        self.conn = conn
        self.fc = fc
        self.target_system = target_system
        self.expected = expected
        self.fetch = ParamFetch(
            tuple(s.name for s in expected),
            interval_s=cfg.param_request_interval_s,
            retries=cfg.param_retries,
            timeout_s=cfg.param_fetch_timeout_s,
        )
        self.origin: OriginSeen | None = None
        self.heartbeats = 0
        self.other_systems = 0
        self.last_local_position_s: float | None = None
        self.last_local_position_ned_m: tuple[float, float, float] | None = None
        self._last_origin_request_s = -math.inf
        self._started = False

    def pump(self, now_s: float) -> None:
        """Handle everything received, then send what is due."""
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                break
            self.handle(msg, now_s)
        if not self._started:
            self.fetch.start(now_s)
            self._started = True
        for name in self.fetch.due(now_s):
            self.conn.mav.param_request_read_send(self.target_system, AUTOPILOT_COMPONENT_ID, name.encode("ascii"), -1)
        if self.origin is None and now_s - self._last_origin_request_s >= ORIGIN_REQUEST_INTERVAL_S:
            self._last_origin_request_s = now_s
            self.conn.mav.command_long_send(
                self.target_system, AUTOPILOT_COMPONENT_ID, MAV_CMD_REQUEST_MESSAGE, 0,
                MSG_ID_GPS_GLOBAL_ORIGIN, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip

    def handle(self, msg: Any, now_s: float) -> None:
        if msg.get_srcSystem() != self.target_system:
            self.other_systems += 1
            return
        kind = msg.get_type()
        if kind == "PARAM_VALUE":
            self.fetch.on_param_value(str(msg.param_id), float(msg.param_value), int(msg.param_type))
        elif kind == "HEARTBEAT":
            self.heartbeats += 1
        elif kind == "GPS_GLOBAL_ORIGIN":
            self.origin = OriginSeen(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        elif kind == "LOCAL_POSITION_NED":
            self.last_local_position_s = now_s
            self.last_local_position_ned_m = (float(msg.x), float(msg.y), float(msg.z))

    @property
    def done(self) -> bool:
        return self._started and self.fetch.state is not FetchState.RUNNING

    def navigating(self, now_s: float) -> bool:
        t = self.last_local_position_s
        return t is not None and now_s - t <= LOCAL_POSITION_FRESH_S

    def report(self) -> ParamReport:
        return check_params(self.expected, self.fetch.values, fc=self.fc)


# ---- config ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class BoardTarget:
    fc: int
    url: str
    system_id: int


def _read_config(path: str | None) -> tuple[dict[str, Any], Px4Config]:
    if path is None:
        return {}, Px4Config()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError([f"{p}: cannot read the config: {exc}"]) from exc
    table = data.get("px4", {})
    problems: list[str] = []
    if not isinstance(table, dict):
        problems.append("px4: expected a table")
        table = {}
    cfg = parse_into(Px4Config, table, "px4", problems)
    if cfg is None or problems:
        raise ConfigError([f"{p}: {m}" for m in problems])
    return data, cfg


def targets(args: argparse.Namespace, data: dict[str, Any]) -> list[BoardTarget]:
    out: list[BoardTarget] = []
    problems: list[str] = []
    for fc in (1, 2):
        table = data.get(f"fc{fc}", {})
        url = getattr(args, f"fc{fc}") or (table.get("url") if isinstance(table, dict) else None)
        sysid = table.get("system_id", fc) if isinstance(table, dict) else fc
        if not isinstance(sysid, int) or not 1 <= sysid <= 255:
            problems.append(f"fc{fc}.system_id: expected an integer 1..255, got {sysid!r}")
            continue
        if url:
            out.append(BoardTarget(fc, str(url), sysid))
    if problems:
        raise ConfigError(problems)
    if not out:
        raise ConfigError(["no board to check: give --config with [fc1]/[fc2] url, or --fc1 URL / --fc2 URL"])
    return out


# ---- table ----------------------------------------------------------------------------------------


def _num(v: float) -> str:
    if not math.isfinite(v):
        return "-"
    return str(int(v)) if v == int(v) else f"{v:.6g}"


def format_table(probe: BoardProbe, now_s: float, show_all: bool) -> list[str]:
    report = probe.report()
    wrong = {m.name for m in report.mismatches}
    rows = [("FC", "PARAMETER", "BOARD", "FILE", "ESSENTIAL", "STATUS")]
    for spec in probe.expected:
        if not show_all and spec.name not in wrong and not spec.essential:
            continue
        got = probe.fetch.values.get(spec.name)
        status = "ok" if spec.name not in wrong else ("NOT READ" if got is None else "DIFFERS")
        rows.append(
            (f"FC{probe.fc}", spec.name, "-" if got is None else _num(got), _num(spec.value),
             "yes" if spec.essential else "", status)
        )  # fmt: skip
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    if probe.origin is None:
        origin = "origin: none reported (the daemon sends it once the EKF navigates on the mocap)"
    else:
        o = probe.origin
        origin = f"origin: lat {o.latitude_deg:.7f} lon {o.longitude_deg:.7f} alt {o.altitude_m:.3f} m"
    nav = "EKF: navigating (LOCAL_POSITION_NED arriving)" if probe.navigating(now_s) else "EKF: no local position"
    lines += [
        f"FC{probe.fc}: {origin}",
        f"FC{probe.fc}: {nav}",
        report.summary() + (" -> ARMING REFUSED" if report.arming_refused else ""),
    ]
    if probe.heartbeats == 0:
        lines.insert(-1, f"FC{probe.fc}: no HEARTBEAT from system {probe.target_system}: is the board on this link?")
    return lines


# ---- command ----------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="daemon config (TOML): [fc1]/[fc2] url and system_id, [px4]")
    parser.add_argument("--fc1", help="FC1 connection (pymavlink URL), overrides the config")
    parser.add_argument("--fc2", help="FC2 connection (pymavlink URL), overrides the config")
    parser.add_argument("--all", action="store_true", help="list every parameter, not only essential/differing")
    parser.add_argument("--timeout", type=float, help="seconds for the whole read (default px4.param_fetch_timeout_s)")


def run(args: argparse.Namespace) -> int:
    try:
        data, cfg = _read_config(args.config)
        boards = targets(args, data)
        if args.timeout is not None:
            cfg = dataclasses.replace(cfg, param_fetch_timeout_s=args.timeout)
        expected = {b.fc: load_params(cfg.param_file(b.fc)) for b in boards}
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return 2
    probes: list[BoardProbe] = []
    conns: list[Any] = []
    try:
        for b in boards:
            try:
                conn = mavutil.mavlink_connection(
                    b.url, source_system=GCS_SYSTEM_ID, source_component=GCS_COMPONENT_ID, dialect="common"
                )
            except Exception as exc:  # pymavlink raises many kinds (serial, socket, value)
                print(f"FC{b.fc}: cannot open {b.url}: {exc}", file=sys.stderr)
                return 1
            conns.append(conn)
            probes.append(BoardProbe(conn, b.fc, b.system_id, expected[b.fc], cfg))
        # "udpout" links need a first datagram before the board knows where to answer: a heartbeat.
        for conn in conns:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        start = time.monotonic()
        while True:
            now = time.monotonic() - start
            for p in probes:
                p.pump(now)
            if all(p.done for p in probes) and (now >= LOCAL_POSITION_FRESH_S or all(p.origin for p in probes)):
                break
            for conn in conns:
                conn.select(0.02)  # bounded wait for the next datagram
        final = time.monotonic() - start
        refused = False
        for p in probes:
            print("\n".join(format_table(p, final, args.all)))
            refused = refused or p.report().arming_refused
        return 1 if refused else 0
    finally:
        for conn in conns:
            conn.close()
