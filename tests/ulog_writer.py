"""A minimal PX4 ULog writer for tests (the sim's emulated boards write no ULog; pyulog only reads).

Follows PX4's "ULog File Format" (docs.px4.io, dev log): a 16-byte header (magic ``ULog`` 0x01 0x12 0x35,
version, start timestamp in us), then messages of ``uint16 size, uint8 type, payload``: a flag-bits message
'B', one format 'F' per topic ("name:type field;..."), an info 'I' (``sys_name``), then the data section:
'A' (subscribe a topic as a message id) and 'D' (message id, the fields packed little-endian in the format's
order). Enough for pyulog to read the topics back exactly as PX4's logger writes them.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path

MAGIC = b"ULog\x01\x12\x35"
_TYPES = {
    "uint64_t": "Q",
    "int64_t": "q",
    "uint32_t": "I",
    "int32_t": "i",
    "uint16_t": "H",
    "uint8_t": "B",
    "float": "f",
    "double": "d",
    "bool": "?",
}

#: the PX4 topics the merge reads, with (a subset of) PX4's fields
FORMATS: dict[str, tuple[tuple[str, str], ...]] = {
    "vehicle_local_position": (("uint64_t", "timestamp"), ("float", "x"), ("float", "y"), ("float", "z")),
    "vehicle_local_position_setpoint": (("uint64_t", "timestamp"), ("float", "x"), ("float", "y"), ("float", "z")),
    "actuator_outputs": (("uint64_t", "timestamp"), ("uint32_t", "noutputs"), ("float[16]", "output")),
    "timesync_status": (
        ("uint64_t", "timestamp"),
        ("uint64_t", "remote_timestamp"),
        ("int64_t", "observed_offset"),
        ("int64_t", "estimated_offset"),
        ("uint32_t", "round_trip_time"),
        ("uint8_t", "source_protocol"),
    ),
}


def _msg(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def _pack(fields: tuple[tuple[str, str], ...], values: Sequence[float | Sequence[float]]) -> bytes:
    out = b""
    for (ftype, _name), v in zip(fields, values, strict=True):
        if ftype.endswith("]"):
            base, n = ftype[:-1].split("[")
            seq = list(v)  # type: ignore[arg-type]
            out += struct.pack(f"<{int(n)}{_TYPES[base]}", *seq)
        else:
            code = _TYPES[ftype]
            out += struct.pack("<" + code, int(v) if code in "QqIiHB" else v)  # type: ignore[arg-type]
    return out


def write_ulog(path: Path, topics: dict[str, list[Sequence[float | Sequence[float]]]], start_us: int = 0) -> None:
    """``topics``: name -> rows of field values in FORMATS[name]'s order (timestamp first, board us)."""
    out = bytearray(MAGIC + bytes([1]) + struct.pack("<Q", start_us))
    out += _msg(b"B", bytes(8) + bytes(8) + struct.pack("<3Q", 0, 0, 0))
    for name in topics:
        fmt = name + ":" + "".join(f"{t} {n};" for t, n in FORMATS[name])
        out += _msg(b"F", fmt.encode())
    key = b"char[7] sys_name"
    out += _msg(b"I", bytes([len(key)]) + key + b"PX4-sim")
    rows: list[tuple[int, int, bytes]] = []
    for msg_id, (name, data) in enumerate(topics.items()):
        out += _msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode())
        for r in data:
            rows.append((int(r[0]), msg_id, _pack(FORMATS[name], r)))  # type: ignore[arg-type]
    for _t, msg_id, payload in sorted(rows, key=lambda x: (x[0], x[1])):
        out += _msg(b"D", struct.pack("<H", msg_id) + payload)
    path.write_bytes(bytes(out))
