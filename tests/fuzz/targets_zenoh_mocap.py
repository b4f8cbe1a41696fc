"""Fuzz target: a zenoh mocap payload as the daemon handles it (``ZenohDecoder`` + ``MocapRelay``,
tests/fuzz/mocap_check.py): only ZenohPayloadError (never ValueError, RecursionError or OverflowError from a
5,000-digit integer, deep nesting or 1e42), and no impossible value in the ODOMETRY it would send."""

from __future__ import annotations

import json
from functools import partial

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.zenoh_source import ZenohDecoder, ZenohPayloadError
from tests.fuzz.harness import FuzzTarget
from tests.fuzz.mocap_check import check_forwarded, forwarded

CFG = MocapConfig(body="SPERO", source="zenoh", rate_hz=100.0)
POS = [1.5, -0.25, 1.2]


def _pose(frame: int, pos: list[float], **extra: object) -> dict[str, object]:
    return {"body": "SPERO", "frame": frame, "pos_m": pos, "q_wxyz": [0.99, 0.0, 0.0, 0.141], **extra}


PRIMER = [json.dumps(_pose(999, POS)).encode()]


def _seeds() -> list[bytes]:
    near = [POS[0] + 0.003, POS[1], POS[2]]
    return [
        json.dumps(_pose(1000, near)).encode(),
        json.dumps([_pose(1000, near, quality=0.9), {**_pose(1000, near), "body": "SPERO_rotor"}]).encode(),
        json.dumps(_pose(1000, near, occluded=False, quality=1)).encode(),
        b'{"body": "SPERO", "frame": 1000, "pos_m": [1e42, 0, 0], "q_wxyz": [1, 0, 0, 0]}',  # issue 14
        b'{"body": "SPERO", "frame": ' + b"9" * 5000 + b', "pos_m": [1, 2, 3], "q_wxyz": [1, 0, 0, 0]}',
        b"[" * 3000 + b"]" * 3000,
        '{"body": "SPÉRO\\u0000", "frame": 1000, "pos_m": [1, 2, 3], "q_wxyz": [1, 0, 0, 0]}'.encode(),
    ]


TARGETS = [
    FuzzTarget(
        "zenoh-mocap",
        _seeds,
        partial(forwarded, CFG, partial(ZenohDecoder, CFG), PRIMER),
        (ZenohPayloadError,),
        check_forwarded(CFG, (POS[0], -POS[1], -POS[2])),
        max_len=16 * 1024,
    ),
]
