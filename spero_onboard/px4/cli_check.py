"""``spero-onboard px4 check``: the preflight parameter and origin checks against the boards, by hand.

An outside tool, never beside a running daemon: it refuses while the daemon holds its lock
(``[daemon] state_file`` + ``.lock``), since a second MAVLink user on the boards' links disturbs the
daemon (and a PX4 UDP link answers only its first partner anyway). It opens its own pymavlink
connection to each board as a ground station (system 255), asks AUTOPILOT_VERSION (SITL or a real
board: ``board.BoardKind``), reads the parameters of the board's file with PARAM_REQUEST_READ (the
same ``ParamFetch`` and ``check_params`` the daemon uses; PARAM_ERROR = unknown), asks for the board's
GPS_GLOBAL_ORIGIN, reads the estimator's own ESTIMATOR_STATUS flags (LOCAL_POSITION_NED arrives valid
or not, so its arrival says nothing), and prints a table. ``--load`` sets every differing value of the
file first (PARAM_SET; PX4 applies reboot-required ones at the next boot: "set, reboot needed"), and
``--reboot`` then reboots the board (disarmed only) and checks again. Exit 0 when every parameter
of every board is right (essential values, and every name the board should have), 1 otherwise (a board
that does not answer counts as wrong), 2 on a bad config.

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

from spero_onboard.app.state_file import DaemonLock
from spero_onboard.config.loader import parse_into
from spero_onboard.config.schema import DaemonConfig
from spero_onboard.errors import ConfigError
from spero_onboard.px4.board import BoardIdentity, BoardKind, identity_from, kind_of
from spero_onboard.px4.config import Px4Config
from spero_onboard.px4.metadata import board_only, reboot_required
from spero_onboard.px4.params import ParamSpec, encode_param_value, load_params, values_equal
from spero_onboard.px4.preflight import FetchState, ParamFetch, ParamReport, ParamStatus, check_params

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER
AUTOPILOT_COMPONENT_ID = 1
MAV_CMD_REQUEST_MESSAGE = 512
MSG_ID_GPS_GLOBAL_ORIGIN = 49
MSG_ID_AUTOPILOT_VERSION = 148
MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN = 246
ORIGIN_REQUEST_INTERVAL_S = 1.0
IDENTITY_REQUEST_INTERVAL_S = 1.0
IDENTITY_WAIT_S = 3.0  # after the parameters, wait this long for AUTOPILOT_VERSION (then: unknown, a real board)
LOCAL_POSITION_FRESH_S = 0.5
ESTIMATOR_WAIT_S = 1.5  # listen at least this long: ESTIMATOR_STATUS comes at 1 Hz
ESTIMATOR_STATUS_FRESH_S = 3.0  # PX4 streams it at 1 Hz in onboard mode
ESTIMATOR_POS_HORIZ_REL = 8  # the local horizontal position is valid
ESTIMATOR_PRED_POS_HORIZ_REL = 256  # horizontal aiding (here: vision) is active
SET_RETRY_S = 0.5
REBOOT_SILENCE_S = 1.5  # heartbeats silent this long after the reboot command: the board is rebooting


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
        self.heartbeat_sysids: set[int] = set()  # PX4 autopilots heard (MAV_SYS_ID in force)
        self.last_local_position_s: float | None = None
        self.last_local_position_ned_m: tuple[float, float, float] | None = None
        self.identity: BoardIdentity | None = None
        self.estimator_flags: int | None = None
        self.last_estimator_status_s: float | None = None
        self.load = False  # --load: PARAM_SET every differing value once the first read is done
        self.reboot = False  # --reboot: then reboot the board (disarmed) and read everything again
        self.set_names: set[str] = set()  # names this run set (their echo seen)
        self.reboot_pending: set[str] = set()  # reboot-required names set since the board's last boot
        self.notes: list[str] = []
        self.phase = "read"  # read -> (load -> verify) -> (reboot -> reread) -> done
        self._to_set: dict[str, ParamSpec] = {}
        self._last_set_s = -math.inf
        self._last_heartbeat_s: float | None = None
        self._went_silent = False
        self._phase_s = 0.0
        self._last_origin_request_s = -math.inf
        self._last_identity_request_s = -math.inf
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
            self._phase_s = now_s
        self._advance(now_s)
        for name in self.fetch.due(now_s):
            self.conn.mav.param_request_read_send(self.target_system, AUTOPILOT_COMPONENT_ID, name.encode("ascii"), -1)
        if self.identity is None and now_s - self._last_identity_request_s >= IDENTITY_REQUEST_INTERVAL_S:
            self._last_identity_request_s = now_s
            self.conn.mav.command_long_send(
                self.target_system, AUTOPILOT_COMPONENT_ID, MAV_CMD_REQUEST_MESSAGE, 0,
                MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip
        if self.origin is None and now_s - self._last_origin_request_s >= ORIGIN_REQUEST_INTERVAL_S:
            self._last_origin_request_s = now_s
            self.conn.mav.command_long_send(
                self.target_system, AUTOPILOT_COMPONENT_ID, MAV_CMD_REQUEST_MESSAGE, 0,
                MSG_ID_GPS_GLOBAL_ORIGIN, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip

    # ---- phases ------------------------------------------------------------------------------------
    def _fetch_over(self, now_s: float) -> bool:
        return self.fetch.state is not FetchState.RUNNING and (
            self.identity is not None or now_s - self._phase_s >= IDENTITY_WAIT_S
        )

    def _set_phase(self, phase: str, now_s: float) -> None:
        self.phase = phase
        self._phase_s = now_s

    def _advance(self, now_s: float) -> None:
        if self.phase == "read" and self._fetch_over(now_s):
            if self.load:
                self._to_set = self._differing()
                self._set_phase("load", now_s)
            else:
                self._set_phase("done", now_s)
        if self.phase == "load":
            self._send_sets(now_s)
            if not self._to_set or now_s - self._phase_s >= self.fetch.timeout_s:
                self.notes += [f"FC{self.fc}: {n} not set: no PARAM_VALUE echo" for n in sorted(self._to_set)]
                self.fetch.start(now_s)
                self._set_phase("verify", now_s)
        elif self.phase in ("verify", "reread") and self._fetch_over(now_s):
            if self.phase == "verify" and self.reboot and self.reboot_pending:
                self.conn.mav.command_long_send(
                    self.target_system, AUTOPILOT_COMPONENT_ID, MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0,
                    1, 0, 0, 0, 0, 0, 0,
                )  # fmt: skip
                self.notes.append(f"FC{self.fc}: rebooting the board (reboot-required parameters set)")
                self._set_phase("reboot", now_s)
            else:
                self._set_phase("done", now_s)
        elif self.phase == "reboot":
            silent = self._last_heartbeat_s is None or now_s - self._last_heartbeat_s >= REBOOT_SILENCE_S
            if silent:
                self._went_silent = True
            if self._went_silent and not silent:  # back from the reboot
                self.reboot_pending.clear()
                self.fetch.start(now_s)
                self._set_phase("reread", now_s)
            elif now_s - self._phase_s >= 3 * self.fetch.timeout_s:
                self.notes.append(f"FC{self.fc}: the board did not reboot (armed? PX4 refuses to reboot armed)")
                self._set_phase("done", now_s)

    def _differing(self) -> dict[str, ParamSpec]:
        """What --load sets: every name whose board value differs, except what must not be set: a board-only
        name the board lacks, and SYS_AUTOSTART on a SITL (its rcS would reset every parameter at boot)."""
        report = self.report()
        out: dict[str, ParamSpec] = {}
        specs = {s.name: s for s in self.expected}
        for m in report.mismatches:
            if m.status is ParamStatus.UNKNOWN or (m.missing and board_only(m.name)):
                continue
            if m.name == "SYS_AUTOSTART" and kind_of(self.identity) is BoardKind.SITL:
                continue
            out[m.name] = specs[m.name]
        return out

    def _send_sets(self, now_s: float) -> None:
        if not self._to_set or now_s - self._last_set_s < SET_RETRY_S:
            return
        self._last_set_s = now_s
        for spec in list(self._to_set.values())[:10]:
            self.conn.mav.param_set_send(
                self.target_system, AUTOPILOT_COMPONENT_ID, spec.name.encode("ascii"),
                encode_param_value(spec.value, spec.type), int(spec.type),
            )  # fmt: skip

    @property
    def autostart_changed(self) -> bool:
        return "SYS_AUTOSTART" in self.set_names

    def handle(self, msg: Any, now_s: float) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT" and int(getattr(msg, "autopilot", 0)) == 12:
            self.heartbeat_sysids.add(msg.get_srcSystem())
        if msg.get_srcSystem() != self.target_system:
            self.other_systems += 1
            return
        if kind == "PARAM_VALUE":
            name = str(msg.param_id).rstrip("\x00")
            self.fetch.on_param_value(name, float(msg.param_value), int(msg.param_type))
            spec = self._to_set.get(name)
            echoed = spec is not None and self.phase == "load" and name in self.fetch.values
            if echoed and spec is not None and values_equal(spec, self.fetch.values[name]):
                del self._to_set[name]
                self.set_names.add(name)
                if reboot_required(name):
                    self.reboot_pending.add(name)
        elif kind == "PARAM_ERROR":
            self.fetch.on_param_error(str(msg.param_id), int(msg.error))
        elif kind == "AUTOPILOT_VERSION":
            self.identity = identity_from(msg)
        elif kind == "ESTIMATOR_STATUS":
            self.estimator_flags = int(msg.flags)
            self.last_estimator_status_s = now_s
        elif kind == "HEARTBEAT":
            self.heartbeats += 1
            self._last_heartbeat_s = now_s
        elif kind == "GPS_GLOBAL_ORIGIN":
            self.origin = OriginSeen(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        elif kind == "LOCAL_POSITION_NED":
            self.last_local_position_s = now_s
            self.last_local_position_ned_m = (float(msg.x), float(msg.y), float(msg.z))

    @property
    def done(self) -> bool:
        return self._started and self.phase == "done"

    def navigating(self, now_s: float) -> bool | None:
        """The estimator's own verdict (ESTIMATOR_STATUS: horizontal position valid and aided); None = no
        fresh ESTIMATOR_STATUS, so unknown (LOCAL_POSITION_NED arrives whether valid or not)."""
        t, flags = self.last_estimator_status_s, self.estimator_flags
        if t is None or flags is None or now_s - t > ESTIMATOR_STATUS_FRESH_S:
            return None
        want = ESTIMATOR_POS_HORIZ_REL | ESTIMATOR_PRED_POS_HORIZ_REL
        return flags & want == want

    def report(self) -> ParamReport:
        pending = set(self.reboot_pending)
        sysid = self.fetch.values.get("MAV_SYS_ID")
        if sysid is not None and self.heartbeats and int(sysid) not in self.heartbeat_sysids:
            pending.add("MAV_SYS_ID")  # set, yet the board still speaks as another system: not rebooted since
        return check_params(
            self.expected, self.fetch.values, fc=self.fc, board=kind_of(self.identity), unknown=self.fetch.unknown,
            reboot_pending=pending,
        )  # fmt: skip


# ---- config ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class BoardTarget:
    fc: int
    url: str
    system_id: int


def _state_file(data: dict[str, Any]) -> str:
    """``[daemon] state_file`` of the config (its default without one): the daemon's lock sits beside it."""
    table = data.get("daemon", {})
    value = table.get("state_file") if isinstance(table, dict) else None
    return value if isinstance(value, str) else DaemonConfig().state_file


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
    by_name = {m.name: m for m in report.mismatches}
    wrong = set(by_name)
    rows = [("FC", "PARAMETER", "BOARD", "FILE", "ESSENTIAL", "STATUS")]
    for spec in probe.expected:
        if not show_all and spec.name not in wrong and not spec.essential and spec.name not in report.not_applicable:
            continue
        got = probe.fetch.values.get(spec.name)
        status = "ok" if spec.name not in wrong else by_name[spec.name].status.value
        if spec.name in report.not_applicable:
            status = "n/a (SITL: board-only)"
        elif not show_all and spec.name not in wrong and not spec.essential:
            continue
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
    nav_state = probe.navigating(now_s)
    flags = probe.estimator_flags
    if nav_state is None:
        nav = "EKF: unknown (no ESTIMATOR_STATUS; LOCAL_POSITION_NED alone says nothing: PX4 sends it valid or not)"
    elif nav_state:
        nav = f"EKF: navigating (ESTIMATOR_STATUS flags {flags}: horizontal position valid, vision aiding)"
    else:
        nav = f"EKF: NOT navigating (ESTIMATOR_STATUS flags {flags}: no valid, aided horizontal position)"
    board = probe.identity.describe() if probe.identity is not None else BoardKind.UNKNOWN.value
    lines += [f"FC{probe.fc}: board: {board}", f"FC{probe.fc}: {origin}", f"FC{probe.fc}: {nav}"]
    lines += probe.notes
    if report.reboot_needed:
        lines.append(f"FC{probe.fc}: reboot the board: PX4 applies {', '.join(report.reboot_needed)} only at boot")
    if probe.autostart_changed:
        lines.append(
            f"FC{probe.fc}: SYS_AUTOSTART changed: on the next boot PX4 starts that airframe, whose defaults replace "
            "every parameter left at its default (and QGC's airframe page also sets SYS_AUTOCONFIG, which resets "
            "every parameter): reboot, then load this file again and reboot once more"
        )
    lines.append(report.summary() + (" -> ARMING REFUSED" if report.arming_refused else ""))
    if probe.heartbeats == 0:
        lines.insert(-1, f"FC{probe.fc}: no HEARTBEAT from system {probe.target_system}: {_no_answer_hint(probe)}")
    return lines


def _no_answer_hint(probe: BoardProbe) -> str:
    if probe.other_systems:
        return f"only other systems answer ({sorted(probe.heartbeat_sysids)}): is system_id right?"
    return (
        "is the board on this link? On UDP, PX4 answers only the first partner it heard from, for its whole run: "
        "if the daemon or another tool is already connected to this port, the board answers only that one"
    )


# ---- command ----------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="daemon config (TOML): [fc1]/[fc2] url and system_id, [px4]")
    parser.add_argument("--fc1", help="FC1 connection (pymavlink URL), overrides the config")
    parser.add_argument("--fc2", help="FC2 connection (pymavlink URL), overrides the config")
    parser.add_argument("--all", action="store_true", help="list every parameter, not only essential/differing")
    parser.add_argument("--timeout", type=float, help="seconds for the whole read (default px4.param_fetch_timeout_s)")
    parser.add_argument("--load", action="store_true", help="first set every differing value of the file")
    parser.add_argument("--reboot", action="store_true", help="with --load: reboot the board if it must, check again")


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
    holder = DaemonLock(_state_file(data)).holder()
    if holder is not None:
        print(
            f"the daemon is running (pid {holder or '?'} holds {_state_file(data)}.lock): px4 check would be a second "
            "MAVLink user on the boards' links and disturb it (on UDP the boards answer only the daemon anyway). "
            "Stop it first (systemctl stop spero-onboard), or read its preflight: spero-onboard ground watch",
            file=sys.stderr,
        )
        return 1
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
            probe = BoardProbe(conn, b.fc, b.system_id, expected[b.fc], cfg)
            probe.load, probe.reboot = bool(args.load), bool(args.load and args.reboot)
            probes.append(probe)
        # "udpout" links need a first datagram before the board knows where to answer: a heartbeat.
        for conn in conns:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        start = time.monotonic()
        while True:
            now = time.monotonic() - start
            for p in probes:
                p.pump(now)
            if all(p.done for p in probes) and (now >= ESTIMATOR_WAIT_S or all(p.origin for p in probes)):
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
