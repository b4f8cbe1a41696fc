"""The two small protocols every mocap source implements, and the factories the daemon calls.

A source is split in two (docs/ARCHITECTURE.md, "Mocap timing"):

- the **decoder** (``MocapDecoder``, pure, stateful): one datagram or payload and its arrival time in, the
  configured bodies' ``MocapSample``s out. It raises only its module's documented error (a ``ProtocolError``:
  ``ViconDecodeError``, ``NatNetDecodeError``, ``ZenohPayloadError``). The daemon core owns it, so the raw log
  records the bytes and ``replay`` feeds them through the same decoder;
- the **edge** (``MocapSource``): the socket or the zenoh subscriber. ``read(max_n)`` returns at most
  ``max_n`` datagrams that wait now with their senders ("host:port", for messages), never blocking, after the
  source-host filter; the kernel's drops
  (SO_RXQ_OVFL), foreign senders and (zenoh) oversize payloads are counted here and never reach the decoder.
  Socket edges name their file descriptors (``filenos``: the daemon's loop watches them); the zenoh edge
  calls the ``waker`` it is given (from zenoh's thread, thread-safe) when a payload waits.

``poll(now_ns)`` (read everything + decode, errors counted) is for ``mocap probe`` and the tests; the daemon
reads in bounded batches from its event loop and decodes in ``DaemonCore.on_mocap``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Protocol

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.types import MocapSample

MAX_DATAGRAM = 65535  # the largest UDP payload; also the zenoh mocap payload limit (refused unread above it)


class MocapDecoder(Protocol):
    """Bytes -> samples of the configured bodies, stamped ``arrival_ns`` minus the source's latency.
    ``recorded(data)``, right after ``decode(data, ...)`` returned: the bytes the raw log keeps, ``data`` itself
    or a shorter datagram that decodes to the same samples (Vicon: without the untracked objects)."""

    def decode(self, data: bytes, arrival_ns: int) -> list[MocapSample]: ...

    def recorded(self, data: bytes) -> bytes: ...

    def counters(self) -> Mapping[str, int]: ...


class MocapSource(Protocol):
    """The non-blocking edge of one mocap source (see the module docstring)."""

    def filenos(self) -> Sequence[int]: ...

    def set_waker(self, waker: Callable[[], None] | None) -> None: ...

    def read(self, max_n: int) -> list[tuple[bytes, str]]: ...

    def service(self, now_ns: int) -> None: ...

    def poll(self, now_ns: int) -> list[MocapSample]: ...

    def close(self) -> None: ...

    def counters(self) -> Mapping[str, int]: ...


def tracked_bodies(cfg: MocapConfig) -> tuple[str, ...]:
    """The bodies the relay tracks (vehicle, wing, rotor): the only ones the decoders decode past the name."""
    return tuple(dict.fromkeys(n for n in (cfg.body, cfg.wing_body, cfg.rotor_body) if n))


def open_decoder(cfg: MocapConfig) -> MocapDecoder:
    """The configured source's decoder (pure: no socket). Raises ValueError on an unknown source."""
    if cfg.source == "vicon":
        from spero_onboard.mocap.vicon import ViconDecoder

        return ViconDecoder(cfg)
    if cfg.source == "natnet":
        from spero_onboard.mocap.natnet_source import NatNetDecoder

        return NatNetDecoder(cfg)
    if cfg.source == "zenoh":
        from spero_onboard.mocap.zenoh_source import ZenohDecoder

        return ZenohDecoder(cfg)
    raise ValueError(f"mocap.source: {cfg.source!r} is not vicon, natnet or zenoh")


def open_source(cfg: MocapConfig, decoder: MocapDecoder | None = None) -> MocapSource:
    """Open the configured source's edge ("vicon", "natnet" or "zenoh") around ``decoder`` (default: a new
    one). Raises ValueError on an unknown source."""
    if cfg.source == "vicon":
        from spero_onboard.mocap.vicon import ViconDecoder, ViconSource

        assert decoder is None or isinstance(decoder, ViconDecoder)
        return ViconSource(cfg, decoder=decoder)
    if cfg.source == "natnet":
        from spero_onboard.mocap.natnet_source import NatNetDecoder, NatNetSource

        assert decoder is None or isinstance(decoder, NatNetDecoder)
        return NatNetSource(cfg, decoder=decoder)
    if cfg.source == "zenoh":
        from spero_onboard.mocap.zenoh_source import ZenohDecoder, ZenohSource

        assert decoder is None or isinstance(decoder, ZenohDecoder)
        return ZenohSource(cfg, decoder=decoder)
    raise ValueError(f"mocap.source: {cfg.source!r} is not vicon, natnet or zenoh")


def poll_decoded(source: MocapSource, decoder: MocapDecoder, now_ns: int, errors: dict[str, int]) -> list[MocapSample]:
    """Everything waiting now, decoded at ``now_ns``; a decode error is counted under ``errors["decode_error"]``
    (the decoder's own counters say more)."""
    from spero_onboard.errors import ProtocolError

    out: list[MocapSample] = []
    while True:
        batch = source.read(256)
        for data, _sender in batch:
            try:
                out += decoder.decode(data, now_ns)
            except ProtocolError:
                errors["decode_error"] = errors.get("decode_error", 0) + 1
        if len(batch) < 256:
            return out
