"""The zenoh edge: a subscriber on ``zenoh_key_expr`` whose payloads are poses in the room frame.

Payload schema (UTF-8 JSON), one body or a list of them per sample::

    {"body": "SPERO", "frame": 1234, "pos_m": [x, y, z], "q_wxyz": [w, x, y, z],
     "quality": 0.97, "occluded": false}

Room frame as for Vicon: Z-up, x forward, y left (metres; body-to-room quaternion). ``frame`` is a
counter that increases by one per mocap frame; ``quality`` (0..1) and ``occluded`` are optional.
Zenoh calls back from its own thread: the callback only puts the raw bytes on a ``queue.SimpleQueue``;
``poll`` (the daemon's thread) drains and decodes them, stamping ``capture_ns`` with the poll's ``now_ns``
(minus ``latency_s``). ``fileno()`` is None: the daemon polls this source every tick.
"""

from __future__ import annotations

import json
import logging
import math
import queue
from collections.abc import Mapping
from types import TracebackType
from typing import Any

import zenoh

from spero_onboard.errors import ProtocolError
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.types import MocapSample

log = logging.getLogger(__name__)


class ZenohPayloadError(ProtocolError):
    """A zenoh mocap payload that does not follow the schema."""


def zenoh_config(cfg: MocapConfig) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.zenoh_scouting))
    if cfg.zenoh_connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(cfg.zenoh_connect)))
    if cfg.zenoh_listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(cfg.zenoh_listen)))
    return conf


def decode_payload(data: bytes, capture_ns: int) -> list[MocapSample]:
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ZenohPayloadError(f"payload is not JSON: {exc}") from exc
    items = obj if isinstance(obj, list) else [obj]
    return [_one(it, capture_ns) for it in items]


def _floats(it: dict[str, Any], key: str, n: int) -> tuple[float, ...]:
    v = it.get(key)
    if not isinstance(v, list) or len(v) != n or not all(isinstance(x, int | float) for x in v):
        raise ZenohPayloadError(f"{key!r} must be a list of {n} numbers, got {v!r}")
    return tuple(float(x) for x in v)


def _one(it: Any, capture_ns: int) -> MocapSample:
    if not isinstance(it, dict):
        raise ZenohPayloadError(f"a pose must be a JSON object, got {type(it).__name__}")
    body, frame = it.get("body"), it.get("frame")
    if not isinstance(body, str) or not body:
        raise ZenohPayloadError(f"'body' must be a non-empty string, got {body!r}")
    if not isinstance(frame, int) or isinstance(frame, bool):
        raise ZenohPayloadError(f"'frame' must be an integer, got {frame!r}")
    p = _floats(it, "pos_m", 3)
    q = _floats(it, "q_wxyz", 4)
    quality = it.get("quality")
    if quality is not None and not (isinstance(quality, int | float) and math.isfinite(quality)):
        raise ZenohPayloadError(f"'quality' must be a number in 0..1, got {quality!r}")
    occluded = bool(it.get("occluded", False))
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


class ZenohSource:
    name = "zenoh"

    def __init__(self, cfg: MocapConfig, session: Any | None = None) -> None:
        self._cfg = cfg
        self._queue: queue.SimpleQueue[tuple[bytes, str]] = queue.SimpleQueue()
        self._own = session is None
        self._session = zenoh.open(zenoh_config(cfg)) if session is None else session
        self._sub = self._session.declare_subscriber(cfg.zenoh_key_expr, self._on_sample)
        self._latency_ns = round(cfg.latency_s * 1e9)
        self._counters: dict[str, int] = {"messages": 0, "samples": 0, "decode_error": 0}

    def _on_sample(self, sample: Any) -> None:  # zenoh's thread: hand over, nothing else
        self._queue.put((sample.payload.to_bytes(), str(sample.key_expr)))

    def fileno(self) -> int | None:
        return None

    def poll(self, now_ns: int) -> list[MocapSample]:
        out: list[MocapSample] = []
        while True:
            try:
                data, key = self._queue.get_nowait()
            except queue.Empty:
                break
            self._counters["messages"] += 1
            try:
                out += decode_payload(data, now_ns - self._latency_ns)
            except ZenohPayloadError as exc:
                self._counters["decode_error"] += 1
                n = self._counters["decode_error"]
                if n <= 10 or n % 1000 == 0:
                    log.warning("zenoh mocap: bad payload on %s (%d so far): %s", key, n, exc)
        self._counters["samples"] += len(out)
        return out

    def counters(self) -> Mapping[str, int]:
        return dict(self._counters)

    def close(self) -> None:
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
