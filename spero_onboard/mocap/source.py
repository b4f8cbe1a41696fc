"""The one small protocol every mocap source implements, and the factory the daemon calls."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.types import MocapSample


class MocapSource(Protocol):
    """A poll-style, non-blocking source. ``poll`` drains everything available and never raises on bad
    bytes (it counts them under ``decode_error`` and logs them with the sender's address)."""

    def fileno(self) -> int | None: ...

    def poll(self, now_ns: int) -> list[MocapSample]: ...

    def close(self) -> None: ...

    def counters(self) -> Mapping[str, int]: ...


def open_source(cfg: MocapConfig) -> MocapSource:
    """Open the configured source ("vicon", "natnet" or "zenoh"). Raises ValueError on an unknown one."""
    if cfg.source == "vicon":
        from spero_onboard.mocap.vicon import ViconSource

        return ViconSource(cfg)
    if cfg.source == "natnet":
        from spero_onboard.mocap.natnet_source import NatNetSource

        return NatNetSource(cfg)
    if cfg.source == "zenoh":
        from spero_onboard.mocap.zenoh_source import ZenohSource

        return ZenohSource(cfg)
    raise ValueError(f"mocap.source: {cfg.source!r} is not vicon, natnet or zenoh")
