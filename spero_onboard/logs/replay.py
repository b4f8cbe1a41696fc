"""Replay a recorded run through the same core: ``DaemonCore`` with replay ports and a ManualClock.

``load_run(run_dir)`` reads the raw input log into ticks; ``replay_run(run)`` rebuilds the daemon's core
from the recorded config, parameter files and persisted state (as ``spero_onboard.app.daemon.Daemon``
builds it: the relay, the mocap decoder, the flight-mode core, preflight, both FC sessions), then for every
recorded tick sets the tick's ``LoopHealth``, hands the replay ports that tick's FC1/FC2 frames and ground
commands, calls ``DaemonCore.tick(t_ns)``, compares what the tick produced (state, reason and the digests of
the ModeInputs and ModeOutput) with the recorded RESULT, and then feeds the mocap datagrams that arrived
before the next tick through ``DaemonCore.on_mocap`` at their recorded arrival times (the same decoder and
relay as in flight). The first difference is a divergence: tick number, time, expected vs got.

Everything the daemon sends in replay goes nowhere (the replay ports drop it); what the boards said is
fed back exactly as recorded, so a reply to something the replayed core did differently is not
simulated: replay checks the core is deterministic given its inputs, it is not a simulator.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import json
import logging
import struct
import tempfile
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from spero_onboard import __version__
from spero_onboard.app.build import build_core
from spero_onboard.app.core import DaemonCore
from spero_onboard.app.preflight import LoopHealth
from spero_onboard.app.state_file import StateFile
from spero_onboard.config import parse_config
from spero_onboard.config.schema import Config
from spero_onboard.core.messages import Event, ModeInputs, ModeOutput
from spero_onboard.core.states import FlightState
from spero_onboard.ground.protocol import GroundCommand
from spero_onboard.logs.files import run_dirs
from spero_onboard.logs.rawlog import (
    KIND_EVENT,
    KIND_FC1,
    KIND_FC2,
    KIND_GROUND,
    KIND_HEADER,
    KIND_MOCAP,
    KIND_MOCAP_DATAGRAM,
    KIND_RESULT,
    KIND_TICK,
    RawLogError,
    RawRecord,
    SegmentScan,
    TickResult,
    TickTracker,
    decode_ground,
    decode_loop,
    decode_mocap,
    decode_mocap_datagram,
    decode_result,
    digest_for,
    read_segment,
    segments,
)
from spero_onboard.mocap.types import MocapSample
from spero_onboard.px4.params import parse_params

MAV_COMP_ID_ONBOARD_COMPUTER = 191


@dataclass(slots=True)
class RecordedTick:
    index: int
    t_ns: int
    loop: LoopHealth
    mocap: list[MocapSample] = field(default_factory=list)  # logs from before MOCAP_DATAGRAM records
    fc1: list[bytes] = field(default_factory=list)
    fc2: list[bytes] = field(default_factory=list)
    ground: list[GroundCommand] = field(default_factory=list)
    result: TickResult | None = None  # None: the run ended inside this tick (killed)
    after: list[tuple[int, bytes]] = field(default_factory=list)  # mocap datagrams (arrival ns, bytes) after it


@dataclass(slots=True)
class RecordedRun:
    run_dir: Path
    header: dict[str, Any]
    ticks: list[RecordedTick]
    notes: list[str] = field(default_factory=list)  # truncation, events before the first tick, ...
    before: list[tuple[int, bytes]] = field(default_factory=list)  # mocap datagrams before the first tick


def load_run(run_dir: Path) -> RecordedRun:
    """Read every segment of a run's raw input log. RawLogError names a missing start or a corrupt record."""
    segs = segments(run_dir)
    if not segs:
        raise RawLogError(f"{run_dir}: no raw input log (inputs-*.sprl)")
    return run_from_scans(run_dir, ((seg, read_segment(seg)) for seg in segs), len(segs))


def run_from_scans(run_dir: Path, scans: Iterable[tuple[Path, SegmentScan]], count: int) -> RecordedRun:
    """The recorded run from its ``count`` segments' scans, in order (pure). Raises only RawLogError: a
    segment missing, a cut-off tail anywhere but at the end of the last segment, a record whose payload is
    not what its kind holds (each named by file and byte offset)."""
    header: dict[str, Any] | None = None
    ticks: list[RecordedTick] = []
    before: list[tuple[int, bytes]] = []
    notes: list[str] = []
    unknown = 0
    for n, (seg, scan) in enumerate(scans):
        number = scan.header.get("segment", 0 if header is None else -1)
        if not isinstance(number, int) or isinstance(number, bool):
            raise RawLogError(f"{seg}: the header's segment number is {number!r}, not an integer")
        if header is None:
            header = scan.header
            if number != 0:
                raise RawLogError(
                    f"{seg}: the run's first segments were deleted (disk cap): replay needs the run from its start"
                )
        elif number != n:
            raise RawLogError(f"{seg}: segment {number} where {n} was expected (one missing)")
        if scan.truncated:
            if n != count - 1:
                raise RawLogError(scan.truncated + " (not the last segment: corrupt)")
            notes.append(scan.truncated + "; the last tick is replayed without a recorded result")
        for rec in scan.records:
            try:
                unknown += _add_record(ticks, before, rec, seg)
            except _PAYLOAD_ERRORS as exc:  # CRC-valid but not what its kind holds: a writer bug or a forgery
                raise RawLogError(
                    f"{seg}: record at byte {rec.offset} (kind {rec.kind}, t_ns {rec.t_ns}): bad payload: {exc}"
                ) from exc
    if header is None:
        raise RawLogError(f"{run_dir}: no raw input log segment")
    if unknown:
        notes.append(f"{unknown} records of kinds this version does not know were skipped")
    return RecordedRun(run_dir, header, ticks, notes, before)


#: what decoding a CRC-valid record whose payload is not what its kind holds raises
_PAYLOAD_ERRORS = (struct.error, ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError)


def _add_record(ticks: list[RecordedTick], before: list[tuple[int, bytes]], rec: RawRecord, seg: Path) -> int:
    """Fold one record into the run's ticks (a mocap datagram before the first tick into ``before``); returns 1
    for a kind this version does not know, else 0."""
    cur = ticks[-1] if ticks else None
    if rec.kind == KIND_TICK:
        ticks.append(RecordedTick(len(ticks), rec.t_ns, decode_loop(rec.payload)))
    elif rec.kind == KIND_HEADER:
        raise RawLogError(f"{seg}: a second header record at byte {rec.offset}")
    elif rec.kind == KIND_EVENT:
        return 0
    elif rec.kind == KIND_MOCAP_DATAGRAM:  # between two ticks: fed after the tick it follows
        (cur.after if cur is not None else before).append((rec.t_ns, decode_mocap_datagram(rec.payload)))
    elif cur is None:
        raise RawLogError(f"{seg}: an input record (kind {rec.kind}) at byte {rec.offset} before any tick")
    elif rec.kind == KIND_MOCAP:
        cur.mocap.append(decode_mocap(rec.payload))
    elif rec.kind == KIND_FC1:
        cur.fc1.append(rec.payload)
    elif rec.kind == KIND_FC2:
        cur.fc2.append(rec.payload)
    elif rec.kind == KIND_GROUND:
        cur.ground.append(decode_ground(rec.payload))
    elif rec.kind == KIND_RESULT:
        if rec.t_ns != cur.t_ns or cur.result is not None:
            raise RawLogError(f"{seg}: a result at byte {rec.offset} that belongs to no open tick")
        cur.result = decode_result(rec.payload)
    else:
        return 1
    return 0


# --- replay ports -------------------------------------------------------------------------------------
class _Sink:
    def write(self, buf: bytes) -> None:
        return None


@dataclass(slots=True)
class _Feed:
    tick: RecordedTick | None = None


class ReplayFcPort:
    """``FcPort`` that returns the recorded frames of the current tick (decoded again) and drops sends."""

    def __init__(self, name: str, system_id: int, feed: _Feed) -> None:
        self.name = name
        self._feed = feed
        self._mav = mavlink.MAVLink(_Sink(), srcSystem=system_id, srcComponent=MAV_COMP_ID_ONBOARD_COMPUTER)
        self._decoder = mavlink.MAVLink(None)
        self._decoder.robust_parsing = True
        self.sent = 0
        self.undecodable = 0

    @property
    def mav(self) -> Any:
        return self._mav

    def drain(self, now_ns: int) -> list[Any]:
        tick = self._feed.tick
        if tick is None:
            return []
        out: list[Any] = []
        for raw in tick.fc1 if self.name == "fc1" else tick.fc2:
            msgs = self._decoder.parse_buffer(raw) or []
            if len(msgs) != 1 or msgs[0].get_type() == "BAD_DATA":
                self.undecodable += 1
            out.extend(m for m in msgs if m.get_type() != "BAD_DATA")
        return out

    def send(self, msg: Any, now_ns: int) -> None:
        self._mav.send(msg)
        self.sent += 1

    def send_fields(self, name: str, fields: tuple[Any, ...], now_ns: int) -> None:
        self.send(getattr(self._mav, f"{name}_encode")(*fields), now_ns)

    def counters(self) -> Mapping[str, int]:
        return {"replay_sent": self.sent, "replay_undecodable": self.undecodable}

    def tx_count(self) -> int:
        return 0  # counters() has no "tx" (replay never counts sends for SPAC)

    def close(self) -> None:
        return None


class ReplayMocap:
    """``MocapSource`` of replay: nothing to read (the recorded datagrams go to ``DaemonCore.on_mocap``)."""

    def filenos(self) -> list[int]:
        return []

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        return None

    def read(self, max_n: int) -> list[tuple[bytes, str]]:
        return []

    def service(self, now_ns: int) -> None:
        return None

    def poll(self, now_ns: int) -> list[MocapSample]:
        return []

    def close(self) -> None:
        return None

    def counters(self) -> Mapping[str, int]:
        return {}


class ReplayGround:
    """``GroundPort`` returning the current tick's recorded commands; publications and replies dropped."""

    def __init__(self, feed: _Feed) -> None:
        self._feed = feed

    def publish_state(self, state: FlightState, reason: str, now_s: float) -> None:
        return None

    def publish_pose(
        self,
        pos_ned_m: tuple[float, float, float],
        q_wxyz: tuple[float, float, float, float],
        now_s: float,
        vel_ned_m_s: tuple[float, float, float] | None = None,
    ) -> None:
        return None

    def publish_health(self, health: Mapping[str, object], now_s: float) -> None:
        return None

    def publish_event(self, severity: str, text: str, now_s: float) -> None:
        return None

    def poll_commands(self) -> list[GroundCommand]:
        return list(self._feed.tick.ground) if self._feed.tick is not None else []

    def drain_events(self) -> list[Event]:
        return []  # the link's events were recorded as events; replay compares the tick's results

    def reply(self, cmd: GroundCommand, accepted: bool, reason: str) -> None:
        return None


class _ResultRecorder:
    """The replayed core's InputRecorder: keeps what it needs to compute each tick's result."""

    def __init__(self, digest: Callable[[object], bytes] | None = None) -> None:
        self.tick = TickTracker() if digest is None else TickTracker(digest=digest)

    def record(self, kind: str, t_ns: int, item: object) -> None:
        if kind == "tick":
            self.tick.start()
        elif kind == "inputs" and isinstance(item, ModeInputs):
            self.tick.inputs = item
        elif kind == "output" and isinstance(item, ModeOutput):
            self.tick.output = item


# --- building the core --------------------------------------------------------------------------------
def replay_config(header: Mapping[str, Any], scratch: Path) -> Config:
    """The recorded config, with the recorded PX4 parameter files (written to ``scratch``) and no key files
    (keys only matter to the link edges, which replay does not open)."""
    data = tomllib.loads(str(header["config_text"]))
    px4 = data.setdefault("px4", {})
    for n in (1, 2):
        path = scratch / f"fc{n}.params"
        path.write_text(str(header[f"fc{n}_params_text"]))
        px4[f"fc{n}_params"] = str(path)
    for section in ("fc1", "fc2"):
        if isinstance(data.get(section), dict) and "signing_key_file" in data[section]:
            data[section]["signing_key_file"] = ""
    data.pop("ground", None)  # keys, certificates, replay store: the link's files, which replay does not open
    return parse_config(data, f"{header.get('config_path', 'config')} (recorded in the raw log)")


def build_replay_core(header: Mapping[str, Any], scratch: Path) -> tuple[DaemonCore, _Feed, _ResultRecorder]:
    cfg = replay_config(header, scratch)
    feed = _Feed()
    recorder = _ResultRecorder(digest_for(header))  # the digest the recording used
    state_file = None
    if header.get("state_file_text") is not None:
        path = scratch / "state.json"
        path.write_text(str(header["state_file_text"]))
        state_file = StateFile(str(path))
    core = build_core(  # as the daemon built it (spero_onboard/app/build.py)
        cfg,
        mocap=ReplayMocap(),
        fc1_port=ReplayFcPort("fc1", cfg.fc1.system_id, feed),
        fc2_port=ReplayFcPort("fc2", cfg.fc2.system_id, feed),
        fc1_params=parse_params(str(header["fc1_params_text"]), "fc1 parameters (recorded)"),
        fc2_params=parse_params(str(header["fc2_params_text"]), "fc2 parameters (recorded)"),
        start_ns=int(header["start_ns"]),
        recorder=recorder,
        state_file=state_file,
        dry_run=bool(header.get("dry_run", False)),
        version=str(header.get("software_version", "")),
        config_hash=str(header.get("config_hash", "")),
        ground=ReplayGround(feed) if header.get("ground") else None,
    )
    return core, feed, recorder


# --- the comparison -------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Divergence:
    tick: int
    t_ns: int
    what: str  # "state", or "inputs" / "output" (same state and reason, different ModeInputs / ModeOutput)
    expected: str
    got: str

    def describe(self, start_ns: int) -> str:
        t_s = (self.t_ns - start_ns) / 1e9
        where = f"diverged at tick {self.tick} (t = {t_s:.3f} s after start, t_ns {self.t_ns})"
        if self.what == "state":
            return f"{where}: expected state {self.expected}, got {self.got}"
        return f"{where}: {self.what} differ: expected {self.expected}, got {self.got}"


@dataclass(slots=True)
class ReplayReport:
    run_dir: Path
    start_ns: int
    ticks: int  # ticks replayed
    compared: int  # ticks with a recorded result
    sequence: list[tuple[int, int, str]]  # (first tick, t_ns, state description) at each change
    divergence: Divergence | None  # the first difference of any kind
    state_divergence: Divergence | None  # the first difference of state or reason
    notes: list[str]

    @property
    def ok(self) -> bool:
        return self.divergence is None

    def summary(self) -> str:
        if self.divergence is None:
            return f"{self.run_dir.name}: reproduced exactly ({self.compared} ticks)"
        text = f"{self.run_dir.name}: {self.divergence.describe(self.start_ns)}"
        state = self.state_divergence
        if state is not None and state is not self.divergence:
            text += f"; then the state {state.describe(self.start_ns)}"
        elif state is None:
            text += f"; the state sequence still matched to the end ({self.compared} ticks)"
        return text


def replay_run(run: RecordedRun) -> ReplayReport:
    """Feed every recorded tick through a rebuilt DaemonCore and compare tick by tick. Runs on past a
    difference of inputs or output (to say where the state then diverges) and stops at the first
    difference of state."""
    notes = list(run.notes)
    recorded_version = str(run.header.get("software_version", ""))
    if recorded_version != __version__:
        notes.append(f"recorded by spero-onboard {recorded_version}, replayed by {__version__}")
    start_ns = int(run.header["start_ns"])
    sequence: list[tuple[int, int, str]] = []
    compared = 0
    first: Divergence | None = None
    state_div: Divergence | None = None
    replayed = 0
    last_state = ""
    events_log = logging.getLogger("spero_onboard.events")  # the replayed core's events: recorded already
    was_disabled, events_log.disabled = events_log.disabled, True
    try:
        with tempfile.TemporaryDirectory(prefix="spero-replay-") as scratch:
            core, feed, recorder = build_replay_core(run.header, Path(scratch))
            for t_ns, dgram in run.before:
                core.on_mocap(dgram, t_ns)
            for tick in run.ticks:
                feed.tick = tick
                core.loop = tick.loop
                if tick.mocap:  # a log from before MOCAP_DATAGRAM: its samples were read at the tick's start
                    core.relay_samples(tick.mocap, tick.t_ns)
                core.tick(tick.t_ns)
                replayed += 1
                got = recorder.tick.result()
                for t_ns, dgram in tick.after:  # what arrived before the next tick, in order
                    core.on_mocap(dgram, t_ns)
                if got.state_name() != last_state:
                    last_state = got.state_name()
                    sequence.append((tick.index, tick.t_ns, got.describe()))
                want = tick.result
                if want is None:
                    continue
                compared += 1
                diff = _compare(tick, want, got)
                if diff is None:
                    continue
                first = first or diff
                if diff.what == "state":
                    state_div = diff
                    break
    finally:
        events_log.disabled = was_disabled
    return ReplayReport(run.run_dir, start_ns, replayed, compared, sequence, first, state_div, notes)


def _compare(tick: RecordedTick, want: TickResult, got: TickResult) -> Divergence | None:
    if (want.state, want.reason) != (got.state, got.reason):
        return Divergence(tick.index, tick.t_ns, "state", want.describe(), got.describe())
    if want.inputs_digest != got.inputs_digest:
        state = got.describe()
        return Divergence(
            tick.index,
            tick.t_ns,
            "inputs",
            f"{state} with ModeInputs digest {want.inputs_digest.hex()}",
            f"digest {got.inputs_digest.hex()}",
        )
    if want.output_digest != got.output_digest:
        state = got.describe()
        return Divergence(
            tick.index,
            tick.t_ns,
            "output",
            f"{state} with ModeOutput digest {want.output_digest.hex()}",
            f"digest {got.output_digest.hex()}",
        )
    return None


def find_runs(path: Path) -> list[Path]:
    """``path`` itself when it is one run (holds inputs-*.sprl), else its run directories, oldest first."""
    if segments(path):
        return [path]
    return [r for r in run_dirs(path) if segments(r)]


def header_summary(header: Mapping[str, Any]) -> str:
    keys = ("software_version", "config_hash", "config_path", "start_ns", "dry_run", "ground")
    return json.dumps({k: header.get(k) for k in keys})
