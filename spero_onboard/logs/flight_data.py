"""A recorded flight as time series, read from the daemon's own logs (a run directory) or a sim trace.

``read_run(run_dir)`` reads what ``spero-onboard run`` wrote (docs/logs.md) — nothing else, so it works on a
run directory copied from the Pi:

- the **events log**: the state changes (daemon clock, exact tick), the events, the dry-run actuator values;
- the **tlog** (records read by ``tlog.read_frames``, the frames needed decoded by pymavlink): the measured
  pose (the ODOMETRY the daemon sent, stamped with its capture time: the arrival less ``mocap.latency_s``),
  the pilot's commanded pose (FC2's POSITION_TARGET_LOCAL_NED and ATTITUDE_TARGET, which PX4 streams at 10 Hz
  in onboard mode), FC2's landed and VTOL state (EXTENDED_SYS_STATE, 5 Hz: held per sample in ``landed`` and
  ``vtol_state``), rotor and counterbalance speeds (FC1's RAW_RPM), the actuator commands (DO_SET_ACTUATOR
  to FC1), FC1's outputs (SERVO_OUTPUT_RAW), and each board's TIMESYNC requests (its boot clock against the
  daemon's: ``Flight.clocks``);
- the **raw input log**: the recorded config (system ids, body names) and the mocap samples of the rotor and
  wing bodies, from which the wing's flip is computed as the daemon does (``app.core.wing_flip_deg``).

The commanded position is FC2's setpoint in its EKF's local frame, the measured one the mocap's: they agree
when the EKF navigates on the relayed poses, and an origin sent before vision fusion (SPEC section 3) would
show here as a constant z error, as it would in the air.

Time is the daemon clock in seconds since the daemon started (its first event, ``t0_ns``). The series are on the
measured pose's samples (ODOMETRY, ``rate_hz``): the commanded pose is interpolated linearly between FC2's
samples, the states and FC2's landed flag are held from their last change.

``sim/plots.py`` builds the same structure from the sim's per-tick trace (the mocap's capture against FC2's
setpoint), so ``spero-onboard plot`` draws the same figures, measures the same error
(``spero_onboard.analysis.paper_error``: level roll and pitch while ``vtol_state`` is MC) and cuts the same
phases (a)–(f) from either.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from spero_onboard.core.states import FlightState
from spero_onboard.logs.tlog import read_frames

FloatArray = npt.NDArray[np.float64]

MAV_CMD_DO_SET_ACTUATOR = 187
MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_LANDED_STATE_ON_GROUND = 1
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
#: POSITION_TARGET_LOCAL_NED type_mask bits: x, y, z position ignored; vz
_IGNORE_XYZ = (1, 2, 4)
#: the tlog's messages read_run decodes (the others are skipped unread)
_WANTED = {
    "ODOMETRY": 331,
    "POSITION_TARGET_LOCAL_NED": 85,
    "ATTITUDE_TARGET": 83,
    "EXTENDED_SYS_STATE": 245,
    "RAW_RPM": 339,
    "COMMAND_LONG": 76,
    "SERVO_OUTPUT_RAW": 36,
    "NAMED_VALUE_FLOAT": 251,
    "TIMESYNC": 111,
}
CLIMB_SETPOINT_M_S = 0.05  # FC2's vertical velocity setpoint above this: the pilot's throttle stick is off centre


class FlightLogError(ValueError):
    """A run directory that cannot be read as a flight: names the directory and what is missing."""


@dataclass
class Track:
    """One sampled signal on its own time base (seconds since ``t0``)."""

    t_s: FloatArray
    values: FloatArray  # (n,) or (n, k)

    @staticmethod
    def of(rows: Sequence[tuple[float, ...]], width: int) -> Track:
        if not rows:
            return Track(np.zeros(0), np.zeros((0, width)) if width > 1 else np.zeros(0))
        a = np.asarray(rows, dtype=float)
        return Track(a[:, 0], a[:, 1:] if width > 1 else a[:, 1])

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass
class BoardClock:
    """A board's boot clock against the daemon's, from the TIMESYNC requests the board sent: ``ts1`` is its
    boot clock in ns (PX4 sends ``hrt_absolute_time() * 1000``), the tlog stamp is the daemon clock at receipt,
    so ``offset = daemon clock - board clock`` per request (the one-way latency included: well under a tick
    on a wired link). A reboot restarts the board clock: each boot is kept apart (``boots``)."""

    boots: list[tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]]  # (board_ns, offset_ns) per boot

    @staticmethod
    def from_requests(pairs: list[tuple[int, int]]) -> BoardClock:
        """``pairs``: (board ns, daemon ns at receipt) in the order received."""
        boots: list[tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]] = []
        cur: list[tuple[int, int]] = []
        for b, r in pairs:
            if cur and b < cur[-1][0]:  # the board clock went back: a reboot
                boots.append(_boot(cur))
                cur = []
            cur.append((b, r - b))
        if cur:
            boots.append(_boot(cur))
        return BoardClock(boots)

    def boot_for(self, first_board_ns: int, last_board_ns: int, offset_hint_ns: int | None = None) -> int:
        """Which boot a stretch of board time belongs to: the one whose offset is nearest ``offset_hint_ns``
        (the board's own estimate, from its ulog) when given, else the last one that overlaps it most."""
        if not self.boots:
            raise FlightLogError("no TIMESYNC request from this board in the tlog: cannot align its clock")
        if offset_hint_ns is not None:
            return min(range(len(self.boots)), key=lambda k: abs(int(np.median(self.boots[k][1])) - offset_hint_ns))
        best, best_overlap = len(self.boots) - 1, -1
        for k, (b, _o) in enumerate(self.boots):
            overlap = min(last_board_ns, int(b[-1])) - max(first_board_ns, int(b[0]))
            if overlap >= best_overlap:
                best, best_overlap = k, overlap
        return best

    def to_daemon_ns(self, board_ns: npt.ArrayLike, boot: int) -> npt.NDArray[np.int64]:
        """Board time (one boot) -> daemon clock, the offset interpolated over the boot's requests (clock drift)."""
        b, o = self.boots[boot]
        x = np.asarray(board_ns, dtype=np.int64)
        off = np.interp(x.astype(float), b.astype(float), o.astype(float))
        out: npt.NDArray[np.int64] = x + np.round(off).astype(np.int64)
        return out

    def offset_ns(self, boot: int) -> int:
        return int(np.median(self.boots[boot][1]))


def _boot(rows: list[tuple[int, int]]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    a = np.asarray(rows, dtype=np.int64)
    return a[:, 0], a[:, 1]


@dataclass
class Flight:
    """A flight as time series (see the module docstring); ``t_s`` are the measured pose's sample times."""

    source: str
    title: str
    t0_ns: int
    t_s: FloatArray
    state: npt.NDArray[np.int64]  # the daemon's state number per sample, -1 before the first
    pos_ned_m: FloatArray  # (n, 3) measured
    att_rad: FloatArray  # (n, 3) measured roll, pitch, yaw (ZYX of FRD in NED)
    sp_pos_ned_m: FloatArray  # (n, 3) commanded; NaN where FC2 holds none
    sp_att_rad: FloatArray  # (n, 3)
    landed: npt.NDArray[np.bool_]
    climbing: npt.NDArray[np.bool_]
    vtol_state: npt.NDArray[np.int64]  # FC2's MAV_VTOL_STATE per sample, 0 (UNDEFINED) before the first
    state_changes: list[tuple[float, FlightState, str]] = field(default_factory=list)  # (t_s, state, reason)
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (t_s, severity, text)
    #: the timeline's panels: name -> [(label, Track)], in order
    panels: dict[str, list[tuple[str, Track]]] = field(default_factory=dict)
    clocks: dict[str, BoardClock] = field(default_factory=dict)  # "fc1", "fc2": from their TIMESYNC requests
    epoch_offset_ns: int = 0  # daemon clock + this = Unix ns
    notes: list[str] = field(default_factory=list)


# --- the daemon's logs -------------------------------------------------------------------------------


def _segments(run_dir: Path, stem: str, suffix: str) -> list[Path]:
    return sorted(run_dir.glob(f"{stem}-*{suffix}"), key=lambda p: p.name)


def is_run_dir(path: Path) -> bool:
    return path.is_dir() and bool(_segments(path, "events", ".jsonl") or _segments(path, "flight", ".tlog"))


def _events(run_dir: Path) -> Iterator[dict[str, Any]]:
    for seg in _segments(run_dir, "events", ".jsonl"):
        for n, line in enumerate(seg.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                if n == len(seg.read_text().splitlines()):
                    break  # a line cut off when the process was killed
                raise FlightLogError(f"{seg}:{n}: not JSON ({exc})") from exc
            if isinstance(obj, dict):
                yield obj


def _quat_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _recorded_config(run_dir: Path) -> dict[str, Any]:
    from spero_onboard.logs.rawlog import read_segment, segments

    segs = segments(run_dir)
    if not segs:
        return {}
    try:
        header = read_segment(segs[0]).header
        data = tomllib.loads(str(header.get("config_text", "")))
    except (ValueError, tomllib.TOMLDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


def read_run(run_dir: Path) -> Flight:
    """The flight recorded in one run directory of ``[daemon] log_dir`` (see the module docstring)."""
    from pymavlink.dialects.v20 import common as mavlink

    run_dir = Path(run_dir)
    notes: list[str] = []
    tlogs = _segments(run_dir, "flight", ".tlog")
    if not tlogs:
        raise FlightLogError(f"{run_dir}: no tlog (flight-*.tlog): not a spero-onboard run directory")
    cfg = _recorded_config(run_dir)
    fc1_id = int(cfg.get("fc1", {}).get("system_id", 1))
    fc2_id = int(cfg.get("fc2", {}).get("system_id", 2))
    # events: the epoch mapping, the state changes, what was said
    epoch: int | None = None
    changes_ns: list[tuple[int, FlightState, str]] = []
    said: list[tuple[int, str, str]] = []
    dry: list[tuple[int, list[float | None]]] = []
    for ev in _events(run_dir):
        kind = ev.get("kind")
        if "t_ns" in ev and "t" in ev and epoch is None:
            epoch = round(float(ev["t"]) * 1e9) - int(ev["t_ns"])
        if kind == "state":
            try:
                changes_ns.append((int(ev["t_ns"]), FlightState[str(ev["state"])], str(ev.get("reason", ""))))
            except KeyError:
                continue
        elif kind == "event":
            said.append((int(ev["t_ns"]), str(ev.get("severity", "")), str(ev.get("text", ""))))
        elif kind == "dry_run_actuators":
            dry.append((int(ev["t_ns"]), list(ev.get("values", []))))
    if epoch is None:
        raise FlightLogError(f"{run_dir}: the events log has no timed line: cannot map the tlog's times")
    # t = 0 is the daemon's start (its first event, "starting": DaemonCore.start_ns); in the sim's lockstep
    # the daemon clock is the sim clock, so these times are the sim's
    t0_ns = said[0][0] if said else (changes_ns[0][0] if changes_ns else 0)

    def rel(t_ns: float) -> float:
        return (t_ns - t0_ns) / 1e9

    odom: list[tuple[float, ...]] = []
    pos_sp: list[tuple[float, ...]] = []
    att_sp: list[tuple[float, ...]] = []
    ext: list[tuple[float, ...]] = []
    rpm: dict[int, list[tuple[float, float]]] = {0: [], 1: [], 2: []}
    act: list[tuple[float, ...]] = []
    servo: list[tuple[float, ...]] = []
    named: dict[str, list[tuple[float, float]]] = {}
    ts: dict[int, list[tuple[int, int]]] = {fc1_id: [], fc2_id: []}
    wanted = frozenset(_WANTED.values())
    mav = mavlink.MAVLink(None)
    bad = 0
    for path in tlogs:
        frames, problem = read_frames(path, wanted)
        if problem:
            notes.append(problem)
        for fr in frames:
            src, comp = fr.src_system, fr.src_component
            daemon = comp == MAV_COMP_ID_ONBOARD_COMPUTER
            if daemon and src != fc1_id:
                continue  # what the daemon sent FC2 too (ODOMETRY, NAMED_VALUE_FLOAT): FC1's copy is enough
            try:
                m = mav.decode(bytearray(fr.raw))
            except Exception:  # pymavlink raises its MAVError (bad CRC) and struct errors: count, go on
                bad += 1
                continue
            kind = m.get_type()
            rx_ns = fr.t_us * 1000 - epoch  # the daemon clock at write
            t = rel(rx_ns)
            if kind == "ODOMETRY" and daemon and src == fc1_id:
                # stamped with the capture time on the daemon clock (time_usec, SPEC section 3)
                r, p, y = _quat_to_euler(*m.q)
                odom.append((rel(int(m.time_usec) * 1000), m.x, m.y, m.z, r, p, y))
            elif kind == "POSITION_TARGET_LOCAL_NED" and src == fc2_id and not daemon:
                mask = int(m.type_mask)
                xyz = [math.nan if mask & b else float(v) for b, v in zip(_IGNORE_XYZ, (m.x, m.y, m.z), strict=True)]
                pos_sp.append((t, *xyz, float(m.vz), float(m.yaw)))
            elif kind == "ATTITUDE_TARGET" and src == fc2_id and not daemon:
                if int(m.type_mask) & 128:
                    continue  # attitude ignored
                att_sp.append((t, *_quat_to_euler(*m.q)))
            elif kind == "EXTENDED_SYS_STATE" and src == fc2_id:
                ext.append((t, float(m.landed_state), float(m.vtol_state)))
            elif kind == "RAW_RPM" and src == fc1_id and int(m.index) in rpm:
                rpm[int(m.index)].append((t, float(m.frequency) * RPM_TO_RAD_S))
            elif kind == "COMMAND_LONG" and daemon and int(m.command) == MAV_CMD_DO_SET_ACTUATOR:
                if int(m.target_system) == fc1_id:
                    act.append((t, m.param1, m.param2, m.param3, m.param4, m.param5, m.param6))
            elif kind == "SERVO_OUTPUT_RAW" and src == fc1_id and int(m.port) == 0:
                servo.append((t, *(float(getattr(m, f"servo{i}_raw")) for i in range(1, 7))))
            elif kind == "NAMED_VALUE_FLOAT" and daemon and src == fc1_id:
                named.setdefault(str(m.name), []).append((t, float(m.value)))
            elif kind == "TIMESYNC" and not daemon and src in ts and int(m.tc1) == 0:
                ts[src].append((int(m.ts1), rx_ns))  # a board's request: its clock, our receipt
    if bad:
        notes.append(f"{bad} tlog frame(s) failed to decode (bad CRC): skipped")
    if not odom:
        raise FlightLogError(f"{run_dir}: no ODOMETRY from the daemon in the tlog: no measured pose to plot")
    odom.sort()
    o = np.asarray(odom, dtype=float)
    t_s = o[:, 0]
    n = len(t_s)
    # the commanded pose, linearly between FC2's samples (and not beyond them: NaN outside)
    sp_pos = np.full((n, 3), math.nan)
    sp_att = np.full((n, 3), math.nan)
    climbing = np.zeros(n, dtype=bool)
    if pos_sp:
        ps = np.asarray(pos_sp, dtype=float)
        for k in range(3):
            sp_pos[:, k] = _interp(t_s, ps[:, 0], ps[:, 1 + k])
        vz = _hold(t_s, ps[:, 0], ps[:, 4])
        z_free = _hold(t_s, ps[:, 0], np.isnan(ps[:, 3]).astype(float))
        climbing = (np.abs(np.nan_to_num(vz)) > CLIMB_SETPOINT_M_S) | (z_free > 0.5)
    if att_sp:
        at = np.asarray(att_sp, dtype=float)
        for k in range(3):
            sp_att[:, k] = _interp(t_s, at[:, 0], at[:, 1 + k], angle=True)
    state = np.full(n, -1, dtype=np.int64)
    for t_ns, st, _ in changes_ns:
        state[t_s >= rel(t_ns)] = int(st)
    landed = np.ones(n, dtype=bool)  # unknown is "on the ground": no phase, no RMSE
    vtol_state = np.zeros(n, dtype=np.int64)  # unknown: no commanded roll and pitch (analysis/paper_error.py)
    if ext:
        e = np.asarray(ext, dtype=float)
        landed = _hold(t_s, e[:, 0], e[:, 1], before=float(MAV_LANDED_STATE_ON_GROUND)) == MAV_LANDED_STATE_ON_GROUND
        vtol_state = _hold(t_s, e[:, 0], e[:, 2], before=0.0).astype(np.int64)
    flight = Flight(
        source=f"daemon logs {run_dir.name}",
        title=f"{run_dir.name} (the daemon's logs)",
        t0_ns=t0_ns,
        t_s=t_s,
        state=state,
        pos_ned_m=o[:, 1:4],
        att_rad=o[:, 4:7],
        sp_pos_ned_m=sp_pos,
        sp_att_rad=sp_att,
        landed=landed,
        climbing=climbing,
        vtol_state=vtol_state,
        state_changes=[(rel(t), st, why) for t, st, why in changes_ns],
        events=[(rel(t), sev, text) for t, sev, text in said],
        epoch_offset_ns=epoch,
    )
    flight.clocks = {name: BoardClock.from_requests(ts[sid]) for name, sid in (("fc1", fc1_id), ("fc2", fc2_id))}
    flight.notes += notes
    if not pos_sp:
        flight.notes.append("no POSITION_TARGET_LOCAL_NED from FC2 in the tlog: no commanded position, no errors")
    if not att_sp:
        flight.notes.append("no ATTITUDE_TARGET from FC2 in the tlog: no commanded attitude")
    # the timeline
    panels = flight.panels
    panels["rotor (rad/s)"] = [("RAW_RPM [0]", Track.of(rpm[0], 1))]
    if "rotor_sp" in named:
        panels["rotor (rad/s)"].append(("target (daemon)", Track.of(named["rotor_sp"], 1)))
    cb = [(f"speed {side} (RAW_RPM [{i}])", Track.of(rpm[i], 1)) for i, side in ((1, "left"), (2, "right"))]
    panels["counterbalance speed (rad/s)"] = cb
    commands = Track.of(act, 6)
    source = "DO_SET_ACTUATOR"
    if dry:
        source = "dry run, not sent"
        commands = Track(
            np.asarray([rel(t) for t, _ in dry]),
            np.asarray([[math.nan if v is None else float(v) for v in vals] for _, vals in dry], dtype=float),
        )
    if len(commands):
        v = commands.values
        panels["counterbalances (command)"] = [
            (f"tilt left ({source})", Track(commands.t_s, v[:, 3])),
            (f"tilt right ({source})", Track(commands.t_s, v[:, 4])),
            (f"throttle left ({source})", Track(commands.t_s, v[:, 1])),
            (f"throttle right ({source})", Track(commands.t_s, v[:, 2])),
        ]
        panels["CoP rail (command, -1 fwd .. +1 aft)"] = [(source, Track(commands.t_s, v[:, 5]))]
    if servo:
        sv = Track.of(servo, 6)
        panels["FC1 outputs (PWM us)"] = [
            (f"MAIN{i + 1}", Track(sv.t_s, sv.values[:, i])) for i in range(6) if np.any(sv.values[:, i] > 0)
        ]
    wing = _wing_track(run_dir, cfg, rel)
    if wing is not None:
        panels["wing flip (deg, mocap)"] = [("flip (0 opposite, 190 same)", wing)]
    if ext:
        e = np.asarray(ext, dtype=float)
        panels["FC2 VTOL state"] = [("EXTENDED_SYS_STATE.vtol_state", Track(e[:, 0], e[:, 2]))]
    return flight


def _hold(t: FloatArray, ts: FloatArray, vs: FloatArray, before: float = math.nan) -> FloatArray:
    """The last sample at or before each ``t`` (``before`` ahead of the first)."""
    idx = np.searchsorted(ts, t, side="right") - 1
    out = np.where(idx >= 0, vs[np.clip(idx, 0, len(vs) - 1)], before)
    return np.asarray(out, dtype=float)


def _interp(t: FloatArray, ts: FloatArray, vs: FloatArray, angle: bool = False) -> FloatArray:
    """Linear between samples (an angle through the short way); NaN outside the samples and across a NaN or a
    gap of more than 0.5 s (the stream stopped: nothing was commanded)."""
    out = np.full(len(t), math.nan)
    if len(ts) == 0:
        return out
    j = np.searchsorted(ts, t, side="right")
    for k in range(len(t)):
        i = int(j[k])
        if i == 0:
            continue
        a = i - 1
        if i >= len(ts):
            if t[k] - ts[a] <= 0.15:
                out[k] = vs[a]
            continue
        if ts[i] - ts[a] > 0.5 or not (math.isfinite(vs[a]) and math.isfinite(vs[i])):
            if t[k] - ts[a] <= 0.15:
                out[k] = vs[a]
            continue
        f = (t[k] - ts[a]) / (ts[i] - ts[a]) if ts[i] > ts[a] else 0.0
        d = vs[i] - vs[a]
        if angle:
            d = (d + math.pi) % (2.0 * math.pi) - math.pi
        out[k] = vs[a] + f * d
    return out


def _wing_track(run_dir: Path, cfg: dict[str, Any], rel: Any) -> Track | None:
    """The wing flip from the raw log's mocap samples of the rotor and wing bodies (as the daemon computes it)."""
    from spero_onboard.app.core import wing_flip_deg
    from spero_onboard.logs.rawlog import KIND_MOCAP, RawLogError, decode_mocap, iter_records

    mocap = cfg.get("mocap", {})
    rotor_name, wing_name = mocap.get("rotor_body"), mocap.get("wing_body")
    if not rotor_name or not wing_name:
        return None
    last_rotor: dict[int, tuple[float, float, float, float]] = {}
    rows: list[tuple[float, float]] = []
    try:
        for _header, rec in iter_records(run_dir):
            if rec.kind != KIND_MOCAP:
                continue
            s = decode_mocap(rec.payload)
            if s.occluded:
                continue
            if s.body == rotor_name:
                last_rotor = {s.frame_number: s.q_wxyz}
            elif s.body == wing_name and s.frame_number in last_rotor:
                rows.append((rel(s.capture_ns), wing_flip_deg(last_rotor[s.frame_number], s.q_wxyz)))
    except (RawLogError, OSError, ValueError):
        return None
    return Track.of(rows, 1) if rows else None
