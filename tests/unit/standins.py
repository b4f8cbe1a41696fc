"""Stand-ins shared by the unit tests (each says what real part it replaces)."""

from __future__ import annotations

from collections.abc import Callable

from sim.vicon import ViconObject, encode_frame, euler_xyz_from_quat
from spero_onboard.mocap.types import MocapSample


class QueueMocap:
    """Stand-in MocapSource edge (for a UDP/NatNet/zenoh socket): nothing to read, since a test hands its
    mocap datagrams to ``DaemonCore.on_mocap`` itself, as the daemon's reader does. ``poll`` returns what the
    test queued (for code that polls a source, such as ``mocap probe``)."""

    def __init__(self) -> None:
        self.queue: list[MocapSample] = []
        self.serviced = 0

    def filenos(self) -> list[int]:
        return []

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        return None

    def read(self, max_n: int) -> list[tuple[bytes, str]]:
        return []

    def service(self, now_ns: int) -> None:
        self.serviced += 1

    def poll(self, now_ns: int) -> list[MocapSample]:
        out, self.queue = self.queue, []
        return out

    def close(self) -> None:
        return None

    def counters(self) -> dict[str, int]:
        return {}


def vicon_datagram(
    frame: int,
    pos_m: tuple[float, float, float],
    q_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    body: str = "SPERO",
) -> bytes:
    """One Vicon Tracker datagram (the sim's encoder) with one object, pose in the room frame (m, FLU)."""
    euler = euler_xyz_from_quat(q_wxyz) if q_wxyz != (1.0, 0.0, 0.0, 0.0) else (0.0, 0.0, 0.0)
    pos_mm = (pos_m[0] * 1e3, pos_m[1] * 1e3, pos_m[2] * 1e3)
    (data,) = encode_frame(frame, [ViconObject(body, pos_mm, euler)], block_size=256)
    return data
