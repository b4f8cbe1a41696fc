"""The zenoh edge: a subscriber on ``zenoh_key_expr`` whose payloads are poses in the room frame.

Payload schema (UTF-8 JSON, at most ``MAX_PAYLOAD`` bytes), one body or a list of at most ``MAX_POSES`` per
sample::

    {"body": "SPERO", "frame": 1234, "pos_m": [x, y, z], "q_wxyz": [w, x, y, z],
     "quality": 0.97, "occluded": false}

Room frame as for Vicon: Z-up, x forward, y left (metres; body-to-room quaternion). ``frame`` is a
counter that increases by one per mocap frame (0..2**63-1); ``quality`` (0..1) and ``occluded`` are
optional. Every number must be finite and within float32 (what ODOMETRY carries); a body the relay does
not track is skipped after its name (``untracked``). ``decode_payload`` raises only ZenohPayloadError,
whatever the bytes (size checked before parsing; deep nesting, huge integers and non-UTF-8 are refused).

Zenoh calls back from its own thread: the callback puts the payload on a bounded queue (``QUEUE_MAX``; a
payload beyond it is dropped and counted under ``queue_full``) and, when the queue was empty, wakes the
daemon's loop through the waker it was given (``loop.call_soon_threadsafe``). The loop then ``read``s the
queue in bounded batches and decodes in ``DaemonCore.on_mocap``, stamped with the daemon clock at the read.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
from collections.abc import Callable, Iterable, Mapping
from types import TracebackType
from typing import TYPE_CHECKING, Any

from spero_onboard.errors import ProtocolError
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.source import poll_decoded, tracked_bodies
from spero_onboard.mocap.types import MocapSample

if TYPE_CHECKING:
    import zenoh

log = logging.getLogger(__name__)

MAX_PAYLOAD = 16 * 1024  # a pose is ~150 bytes: anything larger is refused unread
MAX_POSES = 64
QUEUE_MAX = 1024
FLOAT32_MAX = 3.4028234663852886e38
FRAME_MAX = 2**63 - 1


class ZenohPayloadError(ProtocolError):
    """A zenoh mocap payload that does not follow the schema."""


def zenoh_config(cfg: MocapConfig) -> zenoh.Config:
    """The mocap session: exactly the configured endpoints (no default listener on every interface), scouting
    as configured (off by default), zenoh's TLS when ``[mocap.zenoh_tls]`` is given (ground/session.py)."""
    from spero_onboard.ground.session import session_config

    return session_config(cfg.zenoh_connect, cfg.zenoh_listen, cfg.zenoh_scouting, tls=cfg.zenoh_tls)


def decode_payload(
    data: bytes, capture_ns: int, wanted: frozenset[str] | None = None, skipped: list[int] | None = None
) -> list[MocapSample]:
    """The poses of one payload (only the ``wanted`` bodies when given; ``skipped[0]`` counts the others)."""
    if len(data) > MAX_PAYLOAD:
        raise ZenohPayloadError(f"payload of {len(data)} bytes is over {MAX_PAYLOAD}: refused unread")
    try:
        obj = json.loads(data, parse_constant=_no_constant, parse_int=_small_int)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # JSONDecodeError, int digit limit, nesting
        raise ZenohPayloadError(f"payload is not JSON: {str(exc)[:200]}") from None
    items = obj if isinstance(obj, list) else [obj]
    if len(items) > MAX_POSES:
        raise ZenohPayloadError(f"{len(items)} poses in one payload, at most {MAX_POSES}")
    out = []
    for it in items:
        if not isinstance(it, dict):
            raise ZenohPayloadError(f"a pose must be a JSON object, got {type(it).__name__}")
        body = it.get("body")
        if not isinstance(body, str) or not body or len(body) > 64:
            raise ZenohPayloadError(f"'body' must be a name of 1..64 characters, got {_short(body)}")
        if wanted is not None and body not in wanted:
            if skipped is not None:
                skipped[0] += 1
            continue
        out.append(_one(it, body, capture_ns))
    return out


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


def _small_int(text: str) -> int:
    """JSON integers of at most 20 characters (a frame counter needs 19): a 5,000-digit one is refused before
    Python converts it (which would take milliseconds, or raise ValueError past 4,300 digits)."""
    if len(text) > 20:
        raise ValueError(f"an integer of {len(text)} digits")
    return int(text)


def _short(v: object) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _floats(it: dict[str, Any], key: str, n: int) -> tuple[float, ...]:
    v = it.get(key)
    if not isinstance(v, list) or len(v) != n or not all(type(x) in (int, float) for x in v):
        raise ZenohPayloadError(f"{key!r} must be a list of {n} numbers, got {_short(v)}")
    out = []
    for x in v:
        f = float(x) if abs(x) <= FLOAT32_MAX else math.inf  # a huge int: float() would raise OverflowError
        if not abs(f) <= FLOAT32_MAX:
            raise ZenohPayloadError(f"{key!r}: {_short(x)} is not a finite float32")
        out.append(f)
    return tuple(out)


def _one(it: dict[str, Any], body: str, capture_ns: int) -> MocapSample:
    frame = it.get("frame")
    if type(frame) is not int or not 0 <= frame <= FRAME_MAX:
        raise ZenohPayloadError(f"'frame' must be an integer in 0..2**63-1, got {_short(frame)}")
    p = _floats(it, "pos_m", 3)
    q = _floats(it, "q_wxyz", 4)
    quality = it.get("quality")
    if quality is not None and not (type(quality) in (int, float) and abs(quality) <= FLOAT32_MAX):
        raise ZenohPayloadError(f"'quality' must be a number in 0..1, got {_short(quality)}")
    occluded = it.get("occluded", False)
    if type(occluded) is not bool:
        raise ZenohPayloadError(f"'occluded' must be true or false, got {_short(occluded)}")
    return MocapSample(
        "zenoh",
        body,
        frame,
        capture_ns,
        (p[0], p[1], p[2]),
        (q[0], q[1], q[2], q[3]),
        None if quality is None else max(0.0, min(1.0, float(quality))),
        occluded,
    )


class ZenohDecoder:
    """Payloads -> samples of the tracked bodies, stamped ``arrival_ns - latency_s``. Raises only
    ZenohPayloadError. Pure (no zenoh import): the core owns it, replay uses it too."""

    name = "zenoh"

    def __init__(self, cfg: MocapConfig, bodies: Iterable[str] | None = ()) -> None:
        names = tracked_bodies(cfg) if bodies == () else bodies
        self._wanted = None if names is None else frozenset(names)
        self._latency_ns = round(cfg.latency_s * 1e9)
        self._counters: dict[str, int] = {"messages": 0, "samples": 0, "decode_error": 0, "untracked": 0}

    def decode(self, data: bytes, arrival_ns: int) -> list[MocapSample]:
        self._counters["messages"] += 1
        skipped = [0]
        try:
            out = decode_payload(data, arrival_ns - self._latency_ns, self._wanted, skipped)
        except ZenohPayloadError:
            self._counters["decode_error"] += 1
            raise
        self._counters["untracked"] += skipped[0]
        self._counters["samples"] += len(out)
        return out

    def recorded(self, data: bytes) -> bytes:
        return data  # the raw log keeps the whole datagram

    def counters(self) -> Mapping[str, int]:
        return dict(self._counters)


class ZenohSource:
    name = "zenoh"

    def __init__(self, cfg: MocapConfig, session: Any | None = None, decoder: ZenohDecoder | None = None) -> None:
        import zenoh

        self._cfg = cfg
        self.decoder = decoder if decoder is not None else ZenohDecoder(cfg)
        self._queue: queue.Queue[tuple[bytes, str]] = queue.Queue(QUEUE_MAX)
        self._waker: Callable[[], None] | None = None
        self._wake_pending = False
        self._lock = threading.Lock()  # the counters zenoh's thread writes
        self._counters: dict[str, int] = {"received": 0, "queue_full": 0, "oversize": 0}
        self._poll_errors: dict[str, int] = {}
        self._own = session is None
        self._session = zenoh.open(zenoh_config(cfg)) if session is None else session
        self._sub = self._session.declare_subscriber(cfg.zenoh_key_expr, self._on_sample)

    def _on_sample(self, sample: Any) -> None:  # zenoh's thread: hand over, nothing else
        payload = sample.payload
        with self._lock:
            self._counters["received"] += 1
            if len(payload) > MAX_PAYLOAD:  # refused before it is even copied
                self._counters["oversize"] += 1
                return
        try:
            self._queue.put_nowait((payload.to_bytes(), str(sample.key_expr)))
        except queue.Full:
            with self._lock:
                self._counters["queue_full"] += 1
            return
        waker = self._waker
        if waker is not None and not self._wake_pending:
            self._wake_pending = True
            try:
                waker()
            except RuntimeError:  # the loop is closing
                self._wake_pending = False

    def fileno(self) -> int | None:
        return None

    def filenos(self) -> list[int]:
        return []

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        """``waker`` is called from zenoh's thread when a payload waits and no wake is pending (thread-safe:
        the daemon passes ``loop.call_soon_threadsafe`` of its reader)."""
        self._waker = waker
        self._wake_pending = False
        if waker is not None and not self._queue.empty():
            self._wake_pending = True
            waker()

    def read(self, max_n: int) -> list[tuple[bytes, str]]:
        self._wake_pending = False  # cleared before the queue is read: a payload put after this wakes again
        out: list[tuple[bytes, str]] = []
        get = self._queue.get_nowait
        for _ in range(max_n):
            try:
                out.append(get())
            except queue.Empty:
                break
        if len(out) == max_n and not self._queue.empty() and self._waker is not None:
            self._wake_pending = True
            self._waker()  # more than one batch waits: come back on the next loop iteration
        return out

    def service(self, now_ns: int) -> None:
        return None

    def poll(self, now_ns: int) -> list[MocapSample]:
        """Everything queued, decoded at ``now_ns`` (``mocap probe``, tests)."""
        return poll_decoded(self, self.decoder, now_ns, self._poll_errors)

    def counters(self) -> Mapping[str, int]:
        with self._lock:
            edge = dict(self._counters)
        return {**edge, **self.decoder.counters()}

    def close(self) -> None:
        self._waker = None
        try:
            self._sub.undeclare()
        finally:
            if self._own:
                self._session.close()

    def __enter__(self) -> ZenohSource:
        return self

    def __exit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    async def __aenter__(self) -> ZenohSource:
        return self

    async def __aexit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()
