"""Fuzz target: the MAVLink fast path of the daemon's UDP drain (spero_onboard/links/mav2_fast.py).

``parse_datagram`` never raises (its documented contract: a frame pymavlink refuses is a ``None`` entry,
counted as bad data by the link), and it gives exactly what pymavlink's own parser gives for the same
bytes (the check parses every input again with ``parse_char`` alone and compares message types, fields,
raw bytes and headers): the fast path can forward nothing pymavlink would not. Seeds: the frames the
boards send (heartbeat, RC_CHANNELS, EXTENDED_SYS_STATE, RAW_RPM, ATTITUDE, LOCAL_POSITION_NED, PARAM_VALUE,
STATUSTEXT, TIMESYNC), alone and several to a datagram, and a signed one."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import math
from typing import Any

from pymavlink.dialects.v20 import common

from spero_onboard.links.mav2_fast import FastMav2, parse_datagram
from tests.fuzz.harness import FuzzTarget


def _msgs(tx: Any) -> list[Any]:
    return [
        tx.heartbeat_encode(22, 12, 0x81, 0x60000, 4),
        tx.rc_channels_encode(5, 18, *[1000 + 50 * i for i in range(18)], 200),
        tx.extended_sys_state_encode(3, 1),
        tx.raw_rpm_encode(0, 764.0),
        tx.attitude_encode(1234, 0.1, -0.2, math.nan, 0.0, 0.0, 1.5),
        tx.local_position_ned_encode(99, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0),
        tx.param_value_encode(b"EKF2_EV_CTRL", 11.0, 9, 1000, 6),
        tx.statustext_encode(4, b"Preflight Fail: kill switch engaged", 7, 0),
        tx.timesync_encode(0, 123456789),
        tx.command_ack_encode(187, 0),
    ]


def _seeds() -> list[bytes]:
    tx = common.MAVLink(None, srcSystem=2, srcComponent=1)
    frames = [bytes(m.pack(tx)) for m in _msgs(tx)]
    signer = common.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signer.signing.timestamp = 1
    signed = bytes(signer.heartbeat_encode(22, 12, 0, 0, 4).pack(signer))
    return [*frames, b"".join(frames[:4]), b"".join(frames), signed, frames[1] + b"\x00\xfd\x09"]


def _describe(items: list[tuple[Any, int]]) -> list[object]:
    out: list[object] = []
    for msg, badsig in items:
        if msg is None:
            out.append(("exception", badsig))
            continue
        fields = {k: v for k, v in vars(msg).items() if k != "_header"}
        norm = {k: (repr(v) if isinstance(v, float) and math.isnan(v) else v) for k, v in fields.items()}
        out.append((type(msg).__name__, repr(sorted(norm.items())), vars(msg.get_header()), badsig))
    return out


def _parser() -> Any:
    mav = common.MAVLink(None, srcSystem=0, srcComponent=191)
    mav.robust_parsing = True
    return mav


def _parse(data: bytes) -> object:
    mav = _parser()
    return _describe(parse_datagram(mav, data, FastMav2(mav)))


def _check(data: bytes, result: object) -> str | None:
    ref = _parser()
    want = _describe(parse_datagram(ref, data, None))  # pymavlink's parse_char alone
    if result != want:
        return f"fast path gave {str(result)[:120]}, pymavlink {str(want)[:120]}"
    return None


TARGETS = [FuzzTarget("mavlink-fast-path", _seeds, _parse, allowed=(), check=_check, max_len=2048)]
