"""Stand-ins for the daemon's tests (no tests here): an in-memory FcPort and a board-side encoder.

``FakePort`` implements ``spero_onboard.links.port.FcPort`` with a real pymavlink encoder, so what the
daemon sends is packed as real MAVLink 2 bytes and decoded again (``sent``), and what the "board" says
is injected as decoded messages (``inject``).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from typing import Any

from pymavlink.dialects.v20 import common as mavlink

MAV_COMP_ID_ONBOARD_COMPUTER = 191


class _Sink:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, buf: bytes) -> None:
        self.data += buf


class FakePort:
    """An in-memory FC link: ``inject`` board messages, read ``sent`` (decoded) and ``sent_types``."""

    def __init__(self, system_id: int) -> None:
        self._sink = _Sink()
        self._mav = mavlink.MAVLink(self._sink, srcSystem=system_id, srcComponent=MAV_COMP_ID_ONBOARD_COMPUTER)
        self._decoder = mavlink.MAVLink(None)
        self._decoder.robust_parsing = True
        self.inbox: list[Any] = []
        self.sent: list[Any] = []
        self.sent_t_ns: list[int] = []
        self.closed = False

    @property
    def mav(self) -> Any:
        return self._mav

    def drain(self, now_ns: int) -> list[Any]:
        msgs, self.inbox = self.inbox, []
        return msgs

    def send(self, msg: Any, now_ns: int) -> None:
        self._mav.send(msg)
        raw = bytes(self._sink.data)
        self._sink.data.clear()
        for decoded in self._decoder.parse_buffer(raw) or []:
            self.sent.append(decoded)
            self.sent_t_ns.append(now_ns)

    def send_fields(self, name: str, fields: tuple[Any, ...], now_ns: int) -> None:
        self.send(getattr(self._mav, f"{name}_encode")(*fields), now_ns)

    def counters(self) -> dict[str, int]:
        return {"tx": len(self.sent)}

    def tx_count(self) -> int:
        return len(self.sent)

    def close(self) -> None:
        self.closed = True

    def inject(self, *msgs: Any) -> None:
        self.inbox.extend(msgs)

    def take(self, kind: str | None = None) -> list[Any]:
        """Sent messages (of ``kind``) since the last take; clears the record."""
        out = [m for m in self.sent if kind is None or m.get_type() == kind]
        self.sent = [m for m in self.sent if not (kind is None or m.get_type() == kind)]
        return out

    def commands(self, command: int) -> list[Any]:
        return [m for m in self.sent if m.get_type() == "COMMAND_LONG" and m.command == command]


class Board:
    """Builds decoded messages as a PX4 board (system ``system_id``, component 1) would send them."""

    def __init__(self, system_id: int) -> None:
        self._sink = _Sink()
        self.mav = mavlink.MAVLink(self._sink, srcSystem=system_id, srcComponent=1)
        self._decoder = mavlink.MAVLink(None)

    def make(self, msg: Any) -> Any:
        self.mav.send(msg)
        raw = bytes(self._sink.data)
        self._sink.data.clear()
        out = self._decoder.parse_buffer(raw)
        assert out is not None
        assert len(out) == 1
        return out[0]

    def heartbeat(self, armed: bool = False) -> Any:
        base_mode = 128 if armed else 0
        return self.make(self.mav.heartbeat_encode(22, 12, base_mode | 1, 0, 4))

    def raw_rpm(self, index: int, rpm: float) -> Any:
        return self.make(self.mav.raw_rpm_encode(index, rpm))

    def timesync_request(self, ts1: int) -> Any:
        return self.make(self.mav.timesync_encode(0, ts1))

    def ack(self, command: int, result: int = 0) -> Any:
        return self.make(self.mav.command_ack_encode(command, result))

    def ext_state(self, vtol_state: int, landed_state: int) -> Any:
        return self.make(self.mav.extended_sys_state_encode(vtol_state, landed_state))

    def rc_channels(self, time_boot_ms: int, channels_us: list[int]) -> Any:
        chans = list(channels_us) + [65535] * (18 - len(channels_us))
        return self.make(self.mav.rc_channels_encode(time_boot_ms, len(channels_us), *chans, 255))

    def local_position(
        self, time_boot_ms: int, pos: tuple[float, float, float], vel: tuple[float, float, float]
    ) -> Any:
        return self.make(self.mav.local_position_ned_encode(time_boot_ms, *pos, *vel))

    def attitude(self, time_boot_ms: int, yaw_rate: float) -> Any:
        return self.make(self.mav.attitude_encode(time_boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_rate))

    def battery(self, volts: float) -> Any:
        mv = round(volts * 1000)
        return self.make(self.mav.sys_status_encode(0, 0, 0, 0, mv, -1, 80, 0, 0, 0, 0, 0, 0))
