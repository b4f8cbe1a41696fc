"""The NatNet edge: command-port handshake, model definitions (ids to names), frames as MocapSamples.

Unicast (``natnet_multicast = ""``): one UDP socket bound to ``natnet_local`` sends NAT_CONNECT,
NAT_REQUEST_MODELDEF and a NAT_KEEPALIVE every second to the server's command port (``listen``, e.g.
"10.0.0.5:1510"); the server answers and streams frames to that socket's address. Multicast: a second
socket bound to ``natnet_data_port`` joins ``natnet_multicast`` on ``natnet_local`` and carries the frames.
Connect is repeated every second until the server info arrives; model definitions are asked for again
(at most once a second) when a frame carries an unknown id or says the tracked models changed.

Axes: Motive streams Y-up by default (``natnet_up_axis = "y"``): the room frame (Z-up) is a +90 deg rotation
about x of it, position (x, -z, y), quaternion (w, x, -z, y). With "z" the wire values are used as they are.
Capture time: receipt minus ``latency_s`` minus Motive's own latency (camera mid-exposure to transmit, from
the frame's stamps, ``natnet_use_stamps``). Quality: 1 - mean marker error / ``natnet_max_error_m``, clamped
to 0..1; tracking invalid = occluded.
"""

from __future__ import annotations

import logging
import math
import socket
from collections.abc import Callable, Mapping
from types import TracebackType

from spero_onboard.mocap.config import MocapConfig, host_port
from spero_onboard.mocap.natnet import (
    NAT_FRAMEOFDATA,
    NAT_MODELDEF,
    NAT_SERVERINFO,
    FrameOfData,
    NatNetDecodeError,
    RigidBody,
    ServerInfo,
    Version,
    connect_request,
    decode_frame,
    decode_model_defs,
    decode_server_info,
    keep_alive,
    model_def_request,
    split_message,
)
from spero_onboard.mocap.source import poll_decoded, tracked_bodies
from spero_onboard.mocap.types import MocapSample
from spero_onboard.mocap.udp import UdpIn, bound_socket

log = logging.getLogger(__name__)
RETRY_NS = 1_000_000_000


def wire_to_room(
    pos: tuple[float, float, float], q_xyzw: tuple[float, float, float, float], up_axis: str
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """NatNet wire values to the room frame (Z-up): (pos_m, q_wxyz)."""
    x, y, z = pos
    qx, qy, qz, qw = q_xyzw
    if up_axis == "y":
        return (x, -z, y), (qw, qx, -qz, qy)
    return (x, y, z), (qw, qx, qy, qz)


class NatNetDecoder:
    """NatNet datagrams (server info, model definitions, frames) -> samples of the tracked bodies, stamped
    ``arrival_ns - latency_s - Motive's own latency``. Raises only NatNetDecodeError. Pure: it keeps the
    server info, the NatNet version and the model definitions (ids to names) it has read, and says what it
    still needs (``want_modeldef``); the edge (``NatNetSource.service``) sends the requests."""

    name = "natnet"

    def __init__(self, cfg: MocapConfig) -> None:
        self._cfg = cfg
        self._latency_ns = round(cfg.latency_s * 1e9)
        self._tracked = frozenset(tracked_bodies(cfg))
        self.server_info: ServerInfo | None = None
        self._version: Version | None = _parse_version(cfg.natnet_version)
        self._names: dict[int, str] = {}
        self._wanted_ids: frozenset[int] = frozenset()
        self.want_modeldef = True
        self._counters: dict[str, int] = dict.fromkeys(
            ("decoded", "samples", "frames", "decode_error", "unknown_id", "untracked", "no_server_info",
             "other_messages"), 0,
        )  # fmt: skip

    @property
    def names(self) -> Mapping[int, str]:
        return dict(self._names)

    def decode(self, data: bytes, arrival_ns: int) -> list[MocapSample]:
        self._counters["decoded"] += 1
        try:
            out = self._handle(data, arrival_ns)
        except NatNetDecodeError:
            self._counters["decode_error"] += 1
            raise
        self._counters["samples"] += len(out)
        return out

    def _handle(self, data: bytes, arrival_ns: int) -> list[MocapSample]:
        msg_id, payload = split_message(data)
        if msg_id == NAT_SERVERINFO:
            self.server_info = decode_server_info(payload)
            if _parse_version(self._cfg.natnet_version) is None:
                self._version = self.server_info.version
            log.info("natnet: server %s, NatNet %d.%d", self.server_info.app_name, *self.server_info.version)
            return []
        if msg_id == NAT_MODELDEF:
            if self._version is None:
                self._counters["no_server_info"] += 1
                return []
            defs = decode_model_defs(payload, self._version)
            self._names = defs.names_by_id()
            self._wanted_ids = frozenset(i for i, n in self._names.items() if n in self._tracked)
            return []
        if msg_id != NAT_FRAMEOFDATA:
            self._counters["other_messages"] += 1
            return []
        if self._version is None:
            self._counters["no_server_info"] += 1
            return []
        frame = decode_frame(payload, self._version, self._wanted_ids, labeled_markers=False)
        self._counters["frames"] += 1
        return self._samples(frame, arrival_ns - self._latency_ns - self.server_latency_ns(frame))

    def server_latency_ns(self, frame: FrameOfData) -> int:
        """Motive's own latency, camera mid-exposure to transmit, from the frame's stamps and the server
        info's clock frequency (``natnet_use_stamps``); 0 when unknown or implausible (outside 0..0.5 s)."""
        si = self.server_info
        if not self._cfg.natnet_use_stamps or si is None or si.clock_frequency_hz <= 0:
            return 0
        ticks = frame.stamp_transmit - frame.stamp_camera_mid_exposure
        latency_ns = round(ticks * 1e9 / si.clock_frequency_hz)
        return latency_ns if 0 <= latency_ns <= 500_000_000 else 0

    def _samples(self, frame: FrameOfData, capture_ns: int) -> list[MocapSample]:
        if frame.tracked_models_changed:
            self.want_modeldef = True
        for rb_id in frame.skipped_ids:
            if rb_id in self._names:
                self._counters["untracked"] += 1
            else:
                self._counters["unknown_id"] += 1
                self.want_modeldef = True
        names = self._names
        return [self.to_sample(rb, names[rb.id], frame.frame_number, capture_ns) for rb in frame.rigid_bodies]

    def to_sample(self, rb: RigidBody, name: str, frame_number: int, capture_ns: int) -> MocapSample:
        pos, q = wire_to_room(rb.pos_m, rb.q_xyzw, self._cfg.natnet_up_axis)
        err = rb.mean_error_m
        quality = max(0.0, min(1.0, 1.0 - err / self._cfg.natnet_max_error_m)) if math.isfinite(err) else 0.0
        return MocapSample("natnet", name, frame_number, capture_ns, pos, q, quality, not rb.tracking_valid)

    def recorded(self, data: bytes) -> bytes:
        return data  # the raw log keeps the whole datagram

    def counters(self) -> Mapping[str, int]:
        return dict(self._counters)


class NatNetSource:
    """The NatNet edge: the command socket (and the multicast data socket), the handshake (``service``)."""

    name = "natnet"

    def __init__(self, cfg: MocapConfig, decoder: NatNetDecoder | None = None) -> None:
        self._cfg = cfg
        self._server = host_port(cfg.listen)
        self.decoder = decoder if decoder is not None else NatNetDecoder(cfg)
        self._counters: dict[str, int] = {}
        host = cfg.source_host
        self._cmd = bound_socket(cfg.natnet_local, 0)
        self._socks = [UdpIn(self._cmd, host, self._counters, "natnet")]
        self._data: socket.socket | None = None
        if cfg.natnet_multicast:
            d = bound_socket("", cfg.natnet_data_port, reuse=True)
            mreq = socket.inet_aton(cfg.natnet_multicast) + socket.inet_aton(cfg.natnet_local)
            d.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
            self._data = d
            self._socks.append(UdpIn(d, host, self._counters, "natnet data"))
        self._last_connect_ns: int | None = None
        self._last_keepalive_ns: int | None = None
        self._last_modeldef_ns: int | None = None
        self._poll_errors: dict[str, int] = {}
        self._turn = 0
        self._send(connect_request())

    @property
    def server_info(self) -> ServerInfo | None:
        return self.decoder.server_info

    @property
    def names(self) -> Mapping[int, str]:
        return self.decoder.names

    def _send(self, data: bytes) -> None:
        try:
            self._cmd.sendto(data, self._server)
        except OSError as exc:
            log.warning("natnet: cannot send to %s:%d: %s", *self._server, exc)

    def fileno(self) -> int | None:
        return (self._data or self._cmd).fileno()

    def filenos(self) -> list[int]:
        """Every socket to watch (command, and the multicast data socket if any)."""
        return [u.fileno() for u in self._socks]

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        return None  # sockets: the daemon's loop watches ``filenos``

    def read(self, max_n: int) -> list[tuple[bytes, str]]:
        """At most ``max_n`` datagrams from the sockets, the one read first taking turns (a flood on one
        socket cannot keep the other unread)."""
        out: list[tuple[bytes, str]] = []
        socks = self._socks
        self._turn = (self._turn + 1) % len(socks)
        for u in socks[self._turn :] + socks[: self._turn]:
            out += [(d, f"{a[0]}:{a[1]}") for d, a in u.read(max_n - len(out))]
        return out

    def poll(self, now_ns: int) -> list[MocapSample]:
        """Read everything waiting, decode it at ``now_ns`` and do the handshake (``mocap probe``, tests)."""
        out = poll_decoded(self, self.decoder, now_ns, self._poll_errors)
        self.service(now_ns)
        return out

    def service(self, now_ns: int) -> None:
        """The handshake the decoder's state asks for: connect until the server info arrives, keep-alive (unicast),
        model definitions when asked for (at most once a second). Sends only."""
        dec = self.decoder
        if dec.server_info is None and (self._last_connect_ns is None or now_ns - self._last_connect_ns >= RETRY_NS):
            if self._last_connect_ns is not None:
                self._send(connect_request())
            self._last_connect_ns = now_ns
        if self._data is None and (self._last_keepalive_ns is None or now_ns - self._last_keepalive_ns >= RETRY_NS):
            if self._last_keepalive_ns is not None:
                self._send(keep_alive())
            self._last_keepalive_ns = now_ns
        if dec.want_modeldef and (self._last_modeldef_ns is None or now_ns - self._last_modeldef_ns >= RETRY_NS):
            self._send(model_def_request())
            self._last_modeldef_ns = now_ns
            dec.want_modeldef = False

    def counters(self) -> Mapping[str, int]:
        return {**self._counters, **self.decoder.counters()}

    def close(self) -> None:
        for u in self._socks:
            u.close()

    def __enter__(self) -> NatNetSource:
        return self

    def __exit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    async def __aenter__(self) -> NatNetSource:
        return self

    async def __aexit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


def _parse_version(text: str) -> Version | None:
    if not text:
        return None
    parts = text.split(".")
    return (int(parts[0]), int(parts[1]) if len(parts) > 1 else 0)
