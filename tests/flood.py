"""Floods for the hostile-network tests (issue 14): junk generators and one paced sender, so the ground, mocap
and FC-link floods can run together (each its own thread, each bounded in count). Loopback only."""

from __future__ import annotations

import json
import random
import time
from collections.abc import Callable, Iterable, Iterator

from spero_onboard.ground.protocol import COMMAND_SCHEMA, GroundCommandKind, sign_command


def ground_junk(n: int, seed: int = 1, key_id: str = "ground") -> Iterator[bytes]:
    """``n`` command payloads the vehicle must refuse, the expensive kinds included: random bytes, oversized
    payloads (refused unread), well-formed commands with a wrong MAC (parsed and HMAC-checked), a command
    signed with a key the vehicle does not have, deep nesting, 5,000-digit integers, non-ASCII."""
    rng = random.Random(seed)
    wrong_key = b"not the vehicle's key, 32 bytes."
    kinds = list(GroundCommandKind)
    for i in range(n):
        pick = i % 6
        if pick == 0:
            yield rng.randbytes(rng.randrange(1, 300))
        elif pick == 1:
            yield b"{" + b" " * 5000 + b"}"
        elif pick in (2, 3):
            yield sign_command(wrong_key, rng.choice(kinds), key_id, time.time_ns(), f"junk{i}")
        elif pick == 4:
            yield b'{"a":' * 150 + b"1" + b"}" * 150
        else:
            head = json.dumps({"cmd": "arm", "id": f"j{i}", "key": key_id}, separators=(",", ":"))[:-1].encode()
            yield (
                head + b',"mac":"' + "é".encode() * 64 + b'","nonce":' + b"9" * 5000 + b',"schema":%d}' % COMMAND_SCHEMA
            )


def paced(
    send: Callable[[bytes], None],
    payloads: Iterable[bytes],
    rate_hz: float,
    *,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    stop: Callable[[], bool] = lambda: False,
) -> int:
    """Send ``payloads`` at ``rate_hz`` on average (in batches of about 1 ms); returns how many were sent.
    The count bounds the flood; ``stop`` ends it early. This paces a load generator: no test asserts on time."""
    t0 = clock()
    sent = 0
    for p in payloads:
        if stop():
            break
        send(p)
        sent += 1
        ahead = sent / rate_hz - (clock() - t0)
        if ahead > 0.001:
            sleep(ahead)
    return sent


def ground_flood(
    connect: list[str],
    vehicle: str,
    n: int,
    rate_hz: float = 20_000.0,
    *,
    sent: list[int] | None = None,
    stop: Callable[[], bool] = lambda: False,
    seed: int = 1,
) -> int:
    """``n`` junk payloads (``ground_junk``) on ``spero/<vehicle>/cmd`` at ``rate_hz``, from a zenoh session of
    its own (plain peer, scouting off, these endpoints); ``sent[0]`` counts as it goes (for a thread that waits
    for the middle of the flood). zenoh's congestion control blocks instead of dropping, so every payload
    reaches the vehicle: the worst case for it. Returns the number sent."""
    import zenoh

    from spero_onboard.ground.session import session_config

    counter = sent if sent is not None else [0]
    session = zenoh.open(session_config(connect, []))
    try:
        pub = session.declare_publisher(f"spero/{vehicle}/cmd", congestion_control=zenoh.CongestionControl.BLOCK)
        deadline = time.monotonic() + 10.0
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)  # the vehicle's subscriber is matched once the session is up

        def send(p: bytes) -> None:
            pub.put(p)
            counter[0] += 1

        return paced(send, ground_junk(n, seed), rate_hz, stop=stop)
    finally:
        session.close()  # type: ignore[no-untyped-call]
