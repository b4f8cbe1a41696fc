"""The zenoh edge of the ground link (vehicle side ``GroundLink``, operator side ``GroundClient``).

Zenoh delivers samples on its own threads; ``GroundLink`` hands them to the daemon's tick through a
thread-safe queue (bounded: overflow is dropped and counted), and the tick drains it with
``poll_commands()``. Authentication runs on the tick (``protocol.CommandVerifier``); a command that
fails it is answered "refused" here and never reaches the daemon. See docs/ground.md for the schema.
"""

from __future__ import annotations

import json
import queue
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Protocol, Self

import zenoh

from spero_onboard import __version__
from spero_onboard.core.states import FlightState
from spero_onboard.errors import LinkError
from spero_onboard.ground.config import GroundConfig
from spero_onboard.ground.protocol import (
    CommandRejected,
    CommandReply,
    CommandVerifier,
    GroundCommand,
    GroundCommandKind,
    key,
    sign_command,
    to_json,
)

MAX_PENDING_COMMANDS = 64
TELEMETRY_TOPICS = ("state", "pose", "health", "events")


class GroundPort(Protocol):
    """What the daemon needs of the ground link; ``GroundLink`` and test/sim fakes implement it."""

    def publish_state(self, state: FlightState, reason: str, now_s: float) -> None: ...

    def publish_pose(
        self,
        pos_ned_m: tuple[float, float, float],
        q_wxyz: tuple[float, float, float, float],
        now_s: float,
        vel_ned_m_s: tuple[float, float, float] | None = None,
    ) -> None: ...

    def publish_health(self, health: Mapping[str, object], now_s: float) -> None: ...

    def publish_event(self, severity: str, text: str, now_s: float) -> None: ...

    def poll_commands(self) -> list[GroundCommand]: ...

    def reply(self, cmd: GroundCommand, accepted: bool, reason: str) -> None: ...


@dataclass(slots=True)
class MemoryGround:
    """A ``GroundPort`` without zenoh, for tests and the sim: records what is published, takes
    commands pushed with ``push`` (already authenticated) and records the replies."""

    published: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    replies: list[CommandReply] = field(default_factory=list)
    _pending: list[GroundCommand] = field(default_factory=list)

    def push(self, cmd: GroundCommand) -> None:
        self._pending.append(cmd)

    def publish_state(self, state: FlightState, reason: str, now_s: float) -> None:
        self.published.append(("state", {"t_s": now_s, "state": state.name, "state_num": int(state), "reason": reason}))

    def publish_pose(
        self,
        pos_ned_m: tuple[float, float, float],
        q_wxyz: tuple[float, float, float, float],
        now_s: float,
        vel_ned_m_s: tuple[float, float, float] | None = None,
    ) -> None:
        self.published.append(("pose", {"t_s": now_s, "pos_ned_m": pos_ned_m, "q_wxyz": q_wxyz, "vel": vel_ned_m_s}))

    def publish_health(self, health: Mapping[str, object], now_s: float) -> None:
        self.published.append(("health", {"t_s": now_s, **health}))

    def publish_event(self, severity: str, text: str, now_s: float) -> None:
        self.published.append(("events", {"t_s": now_s, "severity": severity, "text": text}))

    def poll_commands(self) -> list[GroundCommand]:
        out, self._pending = self._pending, []
        return out

    def reply(self, cmd: GroundCommand, accepted: bool, reason: str) -> None:
        self.replies.append(CommandReply(cmd.cmd_id, cmd.kind.value, accepted, reason))


def zenoh_config(connect: Sequence[str], listen: Sequence[str], scouting: bool) -> zenoh.Config:
    """A peer-mode zenoh config with exactly these endpoints. ``scouting`` false turns multicast and
    gossip scouting off, so nothing is discovered or sent beyond the listed endpoints."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", "true" if scouting else "false")
    conf.insert_json5("scouting/gossip/enabled", "true" if scouting else "false")
    return conf


def _open(conf: zenoh.Config, what: str) -> zenoh.Session:
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise LinkError(f"{what}: cannot open the zenoh session: {exc}") from exc


@dataclass(slots=True)
class GroundCounters:
    received: int = 0
    queue_overflow: int = 0
    publish_errors: int = 0
    replies: int = 0
    refused_unauthenticated: int = 0


@dataclass(slots=True)
class GroundLink:
    """Vehicle side: ``async with GroundLink(cfg, vehicle, key) as g:`` then publish/poll/reply.

    ``wall_clock_ns`` gives the receiver's Unix time for the nonce window (injectable for tests)."""

    config: GroundConfig
    vehicle: str
    key: bytes | None
    wall_clock_ns: Callable[[], int] = time.time_ns
    config_hash: str = ""
    counters: GroundCounters = field(default_factory=GroundCounters)
    verifier: CommandVerifier = field(init=False)
    _session: zenoh.Session | None = None
    _pubs: dict[str, zenoh.Publisher] = field(default_factory=dict)
    _sub: zenoh.Subscriber[None] | None = None
    _inbox: queue.SimpleQueue[bytes] = field(default_factory=queue.SimpleQueue)
    _inbox_len: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _arrived: threading.Event = field(default_factory=threading.Event)

    def __post_init__(self) -> None:
        self.verifier = CommandVerifier(self.key, self.config.replay_window_s)

    # ---- lifecycle ----------------------------------------------------------------------------
    def open(self) -> None:
        conf = zenoh_config(self.config.connect, self.config.listen, self.config.scouting)
        self._session = _open(conf, f"ground link ({self.vehicle})")
        for topic in (*TELEMETRY_TOPICS, "cmd/reply"):
            self._pubs[topic] = self._session.declare_publisher(key(self.vehicle, topic))
        self._sub = self._session.declare_subscriber(key(self.vehicle, "cmd"), self._on_sample)

    def close(self) -> None:
        if self._session is not None:
            try:
                self._session.close()  # type: ignore[no-untyped-call]
            finally:
                self._session = None
                self._pubs.clear()
                self._sub = None

    async def __aenter__(self) -> Self:
        import asyncio

        await asyncio.to_thread(self.open)
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        import asyncio

        await asyncio.to_thread(self.close)

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # ---- zenoh thread -------------------------------------------------------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self._lock:
            if self._inbox_len >= MAX_PENDING_COMMANDS:
                self.counters.queue_overflow += 1
                return
            self._inbox_len += 1
        self._inbox.put(sample.payload.to_bytes())
        self._arrived.set()

    # ---- tick side ----------------------------------------------------------------------------
    def wait_commands(self, timeout_s: float) -> bool:
        """Block until a command payload is queued (tools and tests; the daemon's tick just polls)."""
        return self._arrived.wait(timeout_s)

    def wait_matched(self, topic: str, timeout_s: float) -> bool:
        """Block until some subscriber matches ``spero/<vehicle>/<topic>`` (tools and tests)."""
        pub = self._pubs.get(topic)
        if pub is None:
            return False
        matched = threading.Event()
        listener = pub.declare_matching_listener(lambda st: matched.set() if _matching(st) else None)
        try:
            return _matching(pub.matching_status) or matched.wait(timeout_s)
        finally:
            listener.undeclare()  # type: ignore[no-untyped-call]

    def poll_commands(self) -> list[GroundCommand]:
        self._arrived.clear()
        out: list[GroundCommand] = []
        while True:
            try:
                payload = self._inbox.get_nowait()
            except queue.Empty:
                break
            with self._lock:
                self._inbox_len -= 1
            self.counters.received += 1
            result = self.verifier.verify(payload, self.wall_clock_ns())
            if isinstance(result, CommandRejected):
                self.counters.refused_unauthenticated += 1
                self._put("cmd/reply", CommandReply(result.cmd_id, result.kind, False, result.reason).to_json())
            else:
                out.append(result)
        return out

    def reply(self, cmd: GroundCommand, accepted: bool, reason: str) -> None:
        self.counters.replies += 1
        self._put("cmd/reply", CommandReply(cmd.cmd_id, cmd.kind.value, accepted, reason).to_json())

    def publish_state(self, state: FlightState, reason: str, now_s: float) -> None:
        self._put("state", to_json({"t_s": now_s, "state": state.name, "state_num": int(state), "reason": reason}))

    def publish_pose(
        self,
        pos_ned_m: tuple[float, float, float],
        q_wxyz: tuple[float, float, float, float],
        now_s: float,
        vel_ned_m_s: tuple[float, float, float] | None = None,
    ) -> None:
        body: dict[str, Any] = {"t_s": now_s, "pos_ned_m": list(pos_ned_m), "q_wxyz": list(q_wxyz)}
        body["vel_ned_m_s"] = None if vel_ned_m_s is None else list(vel_ned_m_s)
        self._put("pose", to_json(body))

    def publish_health(self, health: Mapping[str, object], now_s: float) -> None:
        body: dict[str, Any] = {"t_s": now_s, "version": __version__, "config_hash": self.config_hash}
        body.update(health)
        body["ground"] = {"verifier": dict(self.verifier.counters), "queue_overflow": self.counters.queue_overflow}
        self._put("health", to_json(body))

    def publish_event(self, severity: str, text: str, now_s: float) -> None:
        self._put("events", to_json({"t_s": now_s, "severity": severity, "text": text}))

    def _put(self, topic: str, payload: bytes) -> None:
        pub = self._pubs.get(topic)
        if pub is None:
            self.counters.publish_errors += 1
            return
        try:
            pub.put(payload)
        except zenoh.ZError:
            self.counters.publish_errors += 1


def _matching(status: object) -> bool:
    """zenoh's MatchingStatus (its stubs call it bool; the runtime object has ``.matching``)."""
    return bool(getattr(status, "matching", status))


# ---- operator side ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One decoded telemetry message: topic (state, pose, health, events) and its JSON object."""

    topic: str
    body: dict[str, Any]


class GroundClient:
    """Operator side (``ground watch`` / ``ground send``): a blocking client with bounded waits."""

    def __init__(self, connect: Sequence[str], listen: Sequence[str], vehicle: str, scouting: bool = False) -> None:
        self.vehicle = vehicle
        self._conf = zenoh_config(connect, listen, scouting)
        self._session: zenoh.Session | None = None
        self.bad_payloads = 0

    def __enter__(self) -> Self:
        self._session = _open(self._conf, "ground client")
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._session is not None:
            self._session.close()  # type: ignore[no-untyped-call]
            self._session = None

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise LinkError("ground client is not open")
        return self._session

    @contextmanager
    def telemetry(self, topics: Sequence[str] = ("state", "health")) -> Iterator[queue.SimpleQueue[Telemetry]]:
        """Subscribe to telemetry; decoded messages arrive on the yielded queue."""
        q: queue.SimpleQueue[Telemetry] = queue.SimpleQueue()
        prefix = key(self.vehicle, "")

        def on_sample(sample: zenoh.Sample) -> None:
            topic = str(sample.key_expr).removeprefix(prefix)
            try:
                body = json.loads(sample.payload.to_bytes().decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError):
                self.bad_payloads += 1
                return
            if isinstance(body, dict):
                q.put(Telemetry(topic, body))
            else:
                self.bad_payloads += 1

        subs = [self.session.declare_subscriber(key(self.vehicle, t), on_sample) for t in topics]
        try:
            yield q
        finally:
            for s in subs:
                s.undeclare()  # type: ignore[no-untyped-call]

    def send(
        self,
        kind: GroundCommandKind,
        key_bytes: bytes,
        timeout_s: float,
        *,
        sender: str = "ground",
        nonce_ns: int | None = None,
        payload: bytes | None = None,
    ) -> CommandReply | None:
        """Publish a signed command and wait (at most ``timeout_s``, real time) for its reply.

        Waits first for the vehicle's command subscriber to be matched (same bound), so the command is
        not published into a link that has not finished connecting. ``payload`` overrides the bytes sent
        (tests: a tampered or replayed command); its id must then be passed through the payload itself."""
        cmd_id = uuid.uuid4().hex
        if payload is None:
            payload = sign_command(key_bytes, kind, sender, time.time_ns() if nonce_ns is None else nonce_ns, cmd_id)
        else:
            cmd_id = str(json.loads(payload.decode("utf-8")).get("id", ""))
        deadline = time.monotonic() + timeout_s
        replies: queue.SimpleQueue[CommandReply] = queue.SimpleQueue()

        def on_reply(sample: zenoh.Sample) -> None:
            try:
                reply = CommandReply.from_json(sample.payload.to_bytes())
            except (ValueError, KeyError, UnicodeDecodeError):
                self.bad_payloads += 1
                return
            if reply.cmd_id == cmd_id:
                replies.put(reply)

        matched = threading.Event()
        sub = self.session.declare_subscriber(key(self.vehicle, "cmd/reply"), on_reply)
        pub = self.session.declare_publisher(key(self.vehicle, "cmd"))
        listener = pub.declare_matching_listener(lambda status: matched.set() if _matching(status) else None)
        try:
            if _matching(pub.matching_status):
                matched.set()
            if not matched.wait(max(0.0, deadline - time.monotonic())):
                return None
            pub.put(payload)
            try:
                return replies.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return None
        finally:
            listener.undeclare()  # type: ignore[no-untyped-call]
            pub.undeclare()  # type: ignore[no-untyped-call]
            sub.undeclare()  # type: ignore[no-untyped-call]


def _conforms(link: GroundLink, memory: MemoryGround) -> tuple[GroundPort, GroundPort]:
    """Static check (mypy): both implement ``GroundPort``."""
    return link, memory
