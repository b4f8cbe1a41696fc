"""The zenoh edge of the ground link (vehicle side ``GroundLink``, operator side ``GroundClient``).

Vehicle side, off the tick: zenoh calls ``_on_sample`` on its own threads. There a command payload is
measured (over ``MAX_COMMAND_BYTES``: refused unread), parsed and authenticated (``CommandVerifier``), rate
limited per sender (a kill never), its nonce persisted (``ReplayStore``), and the finished
``GroundCommand`` handed to the tick through a lock-guarded hand-off: kills in their own list ahead of
everything, other commands in a bounded queue that evicts its oldest entry (answered "dropped") when full.
A refused command is answered "refused" from there (replies rate limited, so a flood is not echoed back)
and never reaches the daemon. The tick's ``poll_commands()`` only takes what is ready, kills first;
``drain_events()`` gives the link's own events (replay store trouble, a flood) to the daemon's event log.
See docs/ground.md for the schema, the limits and the rig's zenoh security.
"""

from __future__ import annotations

import queue
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol, Self

import zenoh

from spero_onboard import __version__
from spero_onboard.core.messages import Event
from spero_onboard.core.states import FlightState
from spero_onboard.errors import LinkError
from spero_onboard.ground.config import GroundConfig, ZenohTls, ZenohUsrPwd
from spero_onboard.ground.protocol import (
    MAX_COMMAND_BYTES,
    CommandRejected,
    CommandReply,
    CommandVerifier,
    GroundCommand,
    GroundCommandKind,
    RateLimiter,
    decode_telemetry,
    key,
    sign_command,
    to_json,
)
from spero_onboard.ground.replay_store import ReplayStore
from spero_onboard.ground.session import ground_session_config, session_config

MAX_PENDING_COMMANDS = 16  # non-kill commands waiting for the tick; the oldest is dropped beyond
MAX_PENDING_KILLS = 16  # kills waiting; beyond, one pending kill stands for the rest (coalesced, answered)
REFUSAL_REPLIES_PER_S = 20.0  # answers to refused/dropped commands; the rest are counted, not answered
FLOOD_EVENT_INTERVAL_S = 10.0  # at most one "refused N commands" event this often
TELEMETRY_TOPICS = ("state", "pose", "health", "events")
_START_DIRECTIONS = frozenset({GroundCommandKind.ARM, GroundCommandKind.FORWARD_FLIGHT})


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

    def drain_events(self) -> list[Event]: ...

    def reply(self, cmd: GroundCommand, accepted: bool, reason: str) -> None: ...


@dataclass(slots=True)
class MemoryGround:
    """A ``GroundPort`` without zenoh, for tests and the sim: records what is published, takes
    commands pushed with ``push`` (already authenticated) and records the replies."""

    published: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    replies: list[CommandReply] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)  # the link's own events, for drain_events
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
        kills = [c for c in out if c.kind is GroundCommandKind.KILL]
        return kills + [c for c in out if c.kind is not GroundCommandKind.KILL]

    def drain_events(self) -> list[Event]:
        out, self.events = self.events, []
        return out

    def reply(self, cmd: GroundCommand, accepted: bool, reason: str) -> None:
        self.replies.append(CommandReply(cmd.cmd_id, cmd.kind.value, accepted, reason))


def zenoh_config(connect: Sequence[str], listen: Sequence[str], scouting: bool) -> zenoh.Config:
    """A plain peer-mode config (no TLS): ``session.session_config`` with only the endpoints."""
    return session_config(connect, listen, scouting)


def _open(conf: zenoh.Config, what: str) -> zenoh.Session:
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise LinkError(f"{what}: cannot open the zenoh session: {exc}") from exc


@dataclass(slots=True)
class GroundCounters:
    """The link's own counts (published in health under ``ground``)."""

    received: int = 0  # command payloads zenoh delivered
    refused: int = 0  # refused by the verifier (by cause: health.ground.verifier)
    rate_limited: int = 0  # authenticated, over the sender's rate
    dropped_queue_full: int = 0  # authenticated non-kill commands evicted by newer ones
    kills: int = 0  # authenticated kills handed to the tick
    kills_coalesced: int = 0  # kills beyond MAX_PENDING_KILLS while kills were pending (acted on as one)
    kill_wait_polls_max: int = 0  # the most polls a kill waited between arrival and delivery (1 = the next tick)
    replies: int = 0
    replies_suppressed: int = 0  # refusals not answered (over REFUSAL_REPLIES_PER_S)
    publish_errors: int = 0
    replay_store_errors: int = 0
    refused_start_store_unwritable: int = 0  # arm/forward-flight refused: the replay store cannot be written


@dataclass(slots=True)
class _Ready:
    cmd: GroundCommand
    arrived_poll: int  # how many polls had happened when it was handed over


@dataclass(slots=True)
class GroundLink:
    """Vehicle side: ``async with GroundLink(cfg, vehicle, keys) as g:`` then publish/poll/reply.

    ``keys``: key id -> HMAC key (``config.load_keys``). ``replay_file``: where the nonce high-water
    marks are kept ("" = not persisted: tools and tests). ``wall_clock_ns`` gives the receiver's Unix time
    for the nonce window; ``monotonic_s`` the rate limits' time (both injectable for tests)."""

    config: GroundConfig
    vehicle: str
    keys: Mapping[str, bytes]
    replay_file: str = ""
    wall_clock_ns: Callable[[], int] = time.time_ns
    monotonic_s: Callable[[], float] = time.monotonic
    config_hash: str = ""
    counters: GroundCounters = field(default_factory=GroundCounters)
    verifier: CommandVerifier = field(init=False)
    store_problem: str = ""  # the replay store's last problem ("" = fine)
    _store: ReplayStore | None = None
    _limiter: RateLimiter = field(init=False)
    _session: zenoh.Session | None = None
    _pubs: dict[str, zenoh.Publisher] = field(default_factory=dict)
    _sub: zenoh.Subscriber[None] | None = None
    _verify_lock: threading.Lock = field(default_factory=threading.Lock)  # zenoh threads: one payload at a time
    _lock: threading.Lock = field(default_factory=threading.Lock)  # the hand-off (held briefly, never over I/O)
    _kills: list[_Ready] = field(default_factory=list)
    _pending: deque[_Ready] = field(default_factory=deque)
    _events: deque[Event] = field(default_factory=lambda: deque(maxlen=32))
    _polls: int = 0
    _arrived: threading.Event = field(default_factory=threading.Event)
    _reply_tokens: RateLimiter = field(init=False)
    _refused_since_event: dict[str, int] = field(default_factory=dict)
    _last_flood_event_s: float = -1e18

    def __post_init__(self) -> None:
        self.verifier = CommandVerifier(dict(self.keys), self.config.replay_window_s)
        self._limiter = RateLimiter(self.config.command_rate_per_s, self.config.command_burst)
        self._reply_tokens = RateLimiter(REFUSAL_REPLIES_PER_S, round(REFUSAL_REPLIES_PER_S))
        if self.replay_file:
            self._store = ReplayStore(Path(self.replay_file))

    # ---- lifecycle ----------------------------------------------------------------------------
    def open(self) -> None:
        self._load_replay_store()
        conf = ground_session_config(self.config, self.vehicle)
        self._session = _open(conf, f"ground link ({self.vehicle})")
        for topic in (*TELEMETRY_TOPICS, "cmd/reply"):
            self._pubs[topic] = self._session.declare_publisher(key(self.vehicle, topic))
        self._sub = self._session.declare_subscriber(key(self.vehicle, "cmd"), self._on_sample)

    def _load_replay_store(self) -> None:
        """Marks from the store; the floor is now (commands sent before this start are refused)."""
        self.verifier.floor_ns = self.wall_clock_ns()
        if self._store is None:
            return
        loaded = self._store.load()
        self.verifier.high_water_ns.update(loaded.marks)
        if loaded.problem:
            self.store_problem = loaded.problem
            self.counters.replay_store_errors += 1
            self._say("warning", f"ground link: {loaded.problem}; commands sent before this start are refused")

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

    # ---- zenoh threads: parse, authenticate, limit, persist, hand over -------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        size = len(sample.payload)
        if size > MAX_COMMAND_BYTES:  # refused unread: not even copied out of zenoh's buffer
            with self._verify_lock:
                self.counters.received += 1
                self.counters.refused += 1
                self.verifier.counters["too_big"] += 1
                self._note_refusal("too_big")
            self._arrived.set()
            return
        self.handle_payload(sample.payload.to_bytes())

    def handle_payload(self, payload: bytes) -> None:
        """One command payload, as zenoh's callback hands it over (tests call it directly too)."""
        try:
            self._handle(payload)
        finally:
            self._arrived.set()

    def _handle(self, payload: bytes) -> None:
        with self._verify_lock:
            self.counters.received += 1
            result = self.verifier.verify(payload, self.wall_clock_ns())
            if isinstance(result, CommandRejected):
                self.counters.refused += 1
                self._note_refusal(result.counter)
                self._refusal_reply(result.cmd_id, result.kind, result.reason)
                return
            cmd = result
            if cmd.kind is GroundCommandKind.KILL:
                self._hand_over_kill(cmd)  # first: nothing (a slow disk included) delays a kill
                self._persist()
                return
            if not self._limiter.allow(cmd.sender, self.monotonic_s()):
                self.counters.rate_limited += 1
                self._note_refusal("rate_limited")
                self._persist()  # its nonce is spent all the same
                self._refusal_reply(cmd.cmd_id, cmd.kind.value, "rate limited: too many commands from this sender")
                return
            if not self._persist() and cmd.kind in _START_DIRECTIONS:
                self.counters.refused_start_store_unwritable += 1
                self._refusal_reply(cmd.cmd_id, cmd.kind.value,
                                    f"replay store not writable ({self.store_problem}): nothing starts")  # fmt: skip
                return
            evicted = self._hand_over(cmd)
        if evicted is not None:
            self.counters.dropped_queue_full += 1
            self._refusal_reply(evicted.cmd_id, evicted.kind.value, "dropped: too many commands waiting (flood)")

    def _hand_over_kill(self, cmd: GroundCommand) -> None:
        with self._lock:
            self.counters.kills += 1
            if len(self._kills) >= MAX_PENDING_KILLS:
                self.counters.kills_coalesced += 1  # a kill is already waiting: it acts for this one too
            else:
                self._kills.append(_Ready(cmd, self._polls))

    def _hand_over(self, cmd: GroundCommand) -> GroundCommand | None:
        evicted = None
        with self._lock:
            if len(self._pending) >= MAX_PENDING_COMMANDS:
                evicted = self._pending.popleft().cmd
            self._pending.append(_Ready(cmd, self._polls))
        return evicted

    def _persist(self) -> bool:
        """Write the high-water marks; a failure is an event and a health field. True when written."""
        if self._store is None:
            return True
        error = self._store.save(self.verifier.high_water_ns)
        if error and error != self.store_problem:
            self.counters.replay_store_errors += 1
            self._say("critical", f"ground link: {error}; ground arm and forward-flight refused until it is writable")
        elif not error and self.store_problem:
            self._say("notice", "ground link: replay store writable again")
        elif error:
            self.counters.replay_store_errors += 1
        self.store_problem = error
        return not error

    def _note_refusal(self, cause: str) -> None:
        """Count a refusal for the flood event: one event at most every FLOOD_EVENT_INTERVAL_S."""
        self._refused_since_event[cause] = self._refused_since_event.get(cause, 0) + 1
        now = self.monotonic_s()
        if now - self._last_flood_event_s >= FLOOD_EVENT_INTERVAL_S:
            n = sum(self._refused_since_event.values())
            causes = ", ".join(f"{k} {v}" for k, v in sorted(self._refused_since_event.items()))
            first = self._last_flood_event_s < -1e17
            span = "" if first else f" in the last {now - self._last_flood_event_s:.0f} s"
            self._say("warning", f"ground link: refused {n} command{'s' if n != 1 else ''}{span} ({causes})")
            self._refused_since_event.clear()
            self._last_flood_event_s = now

    def _refusal_reply(self, cmd_id: str, kind: str, reason: str) -> None:
        if not self._reply_tokens.allow("", self.monotonic_s()):
            self.counters.replies_suppressed += 1
            return
        self._put("cmd/reply", CommandReply(cmd_id, kind, False, reason).to_json())

    def _say(self, severity: str, text: str) -> None:
        with self._lock:
            self._events.append(Event(severity, text))

    # ---- tick side ----------------------------------------------------------------------------
    def wait_commands(self, timeout_s: float) -> bool:
        """Block until a command payload has been handled since the last poll (accepted or refused: tools
        and tests; the daemon's tick just polls)."""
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
        """The commands authenticated since the last poll, kills first. Cheap: no parsing here."""
        with self._lock:
            self._polls += 1
            self._arrived.clear()
            kills, self._kills = self._kills, []
            others = list(self._pending)
            self._pending.clear()
            polls = self._polls
        for k in kills:
            self.counters.kill_wait_polls_max = max(self.counters.kill_wait_polls_max, polls - k.arrived_poll)
        return [r.cmd for r in kills] + [r.cmd for r in others]

    def drain_events(self) -> list[Event]:
        with self._lock:
            out = list(self._events)
            self._events.clear()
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

    def health(self) -> dict[str, Any]:
        """The link's part of the health record (``health.ground``)."""
        with self._lock:
            pending = len(self._pending) + len(self._kills)
        c = self.counters
        return {
            "verifier": dict(self.verifier.counters),
            "received": c.received, "refused": c.refused, "rate_limited": c.rate_limited,
            "dropped_queue_full": c.dropped_queue_full, "kills": c.kills, "kills_coalesced": c.kills_coalesced,
            "kill_wait_polls_max": c.kill_wait_polls_max, "replies_suppressed": c.replies_suppressed,
            "pending": pending, "publish_errors": c.publish_errors,
            "replay_store": {"path": self.replay_file, "ok": not self.store_problem, "error": self.store_problem,
                             "errors": c.replay_store_errors},
            "queue_overflow": c.dropped_queue_full,
        }  # fmt: skip

    def publish_health(self, health: Mapping[str, object], now_s: float) -> None:
        body: dict[str, Any] = {"t_s": now_s, "version": __version__, "config_hash": self.config_hash}
        body.update(health)
        body["ground"] = self.health()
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
    """Operator side (``ground watch`` / ``ground send``): a blocking client with bounded waits, over a
    session with the same zenoh security as the vehicle's (``tls``/``usrpwd``: this operator's own)."""

    def __init__(
        self,
        connect: Sequence[str],
        listen: Sequence[str],
        vehicle: str,
        scouting: bool = False,
        *,
        tls: ZenohTls | None = None,
        usrpwd: ZenohUsrPwd | None = None,
    ) -> None:
        self.vehicle = vehicle
        self._conf = session_config(connect, listen, scouting, tls=tls, usrpwd=usrpwd)
        self._session: zenoh.Session | None = None
        self.bad_payloads = 0

    @classmethod
    def from_config(cls, cfg: GroundConfig, vehicle: str) -> GroundClient:
        return cls(cfg.connect, cfg.listen, vehicle, cfg.scouting, tls=cfg.tls, usrpwd=cfg.usrpwd)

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
                body = decode_telemetry(sample.payload.to_bytes())
            except ValueError:
                self.bad_payloads += 1
                return
            q.put(Telemetry(topic, body))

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
        key_id: str = "ground",
        nonce_ns: int | None = None,
        payload: bytes | None = None,
    ) -> CommandReply | None:
        """Publish a command signed with ``key_bytes`` (id ``key_id``) and wait (at most ``timeout_s``,
        real time) for its reply.

        Waits first for the vehicle's command subscriber to be matched (same bound), so the command is
        not published into a link that has not finished connecting. ``payload`` overrides the bytes sent
        (tests: a tampered or replayed command); its id must then be passed through the payload itself."""
        cmd_id = uuid.uuid4().hex
        if payload is None:
            payload = sign_command(key_bytes, kind, key_id, time.time_ns() if nonce_ns is None else nonce_ns, cmd_id)
        else:
            try:
                cmd_id = str(decode_telemetry(payload).get("id", ""))
            except ValueError:
                cmd_id = ""
        deadline = time.monotonic() + timeout_s
        replies: queue.SimpleQueue[CommandReply] = queue.SimpleQueue()

        def on_reply(sample: zenoh.Sample) -> None:
            try:
                reply = CommandReply.from_json(sample.payload.to_bytes())
            except ValueError:
                self.bad_payloads += 1
                return
            if reply.cmd_id == cmd_id:
                replies.put(reply)

        matched = threading.Event()
        sub = self.session.declare_subscriber(key(self.vehicle, "cmd/reply"), on_reply)
        # zenoh's QoS: a command is never dropped by zenoh's congestion control and goes ahead of bulk data
        pub = self.session.declare_publisher(
            key(self.vehicle, "cmd"),
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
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
