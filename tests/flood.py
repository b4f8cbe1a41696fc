"""Floods for the hostile-network tests and the bench (issue 14, 16), each bounded in count, loopback only, so
the ground, mocap and FC-link floods can run together.

- A loopback UDP flood (``flood``): a child process sends junk to target addresses at a rate, so a test can check
  that nothing that arrives stops the daemon's tick or its kill::

    with flood([(vicon_addr, "vicon-junk"), (fc1_addr, "mavlink-garbage")], rate_hz=20_000, count=40_000) as f:
        f.wait_sent(1_000)      # the flood is on
        ...                     # trigger what must still work
        assert f.running()

  Kinds of junk (seeded, so a run is reproducible): ``vicon-junk`` (datagrams shaped like a Vicon Tracker frame,
  header and item sizes right, names and values random, some truncated or oversize), ``mavlink-garbage``
  (MAVLink 2 frame starts with random bodies and wrong CRCs, mixed with raw random bytes), ``mavlink-forged``
  (well-formed MAVLink 2 frames, right CRC, that claim to be the boards: FC1's HEARTBEAT "armed" and FC2's
  RC_CHANNELS with the kill switch off, from the flooder's socket: the wrong peer), ``random`` (random
  bytes). Every target is on 127.0.0.1 (the helper refuses anything else); each target gets ``count`` datagrams
  at ``rate_hz``, paced in batches of 1 ms. The child reports how many it has sent on its stdout.
- The ground link's flood (``ground_flood``): junk command payloads (``ground_junk``) on the zenoh command key,
  from a session of its own, paced by ``paced``.
"""

from __future__ import annotations

import contextlib
import json
import random
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from spero_onboard.ground.protocol import COMMAND_SCHEMA, GroundCommandKind, sign_command

KINDS = ("vicon-junk", "mavlink-garbage", "mavlink-forged", "random")
ROOT = Path(__file__).resolve().parents[1]


def junk(kind: str, rng: random.Random) -> bytes:
    """One datagram of ``kind``."""
    if kind == "vicon-junk":
        count = rng.randrange(1, 8)
        items = b"".join(
            struct.pack("<BH", 0, 72)
            + rng.randbytes(24)
            + struct.pack("<6d", *(rng.uniform(-1e6, 1e6) for _ in range(6)))
            for _ in range(count)
        )
        data = struct.pack("<IB", rng.randrange(1 << 32), count + rng.choice((0, 0, 1, 5))) + items
        return data[: rng.randrange(len(data) + 1)] if rng.random() < 0.2 else data.ljust(512, b"\0")
    if kind == "mavlink-forged":
        return forged_frame(rng, rng.choice((1, 2)), 1)
    if kind == "mavlink-garbage":
        if rng.random() < 0.5:
            body_len = rng.randrange(1, 200)
            head = struct.pack("<BBBBBBBHB", 0xFD, body_len, 0, 0, rng.randrange(256), 1, 1, rng.randrange(300), 0)
            return head + rng.randbytes(body_len + 2)  # the CRC is random: wrong
        return rng.randbytes(rng.randrange(16, 300))
    return rng.randbytes(rng.randrange(1, 1024))


def forged_frame(rng: random.Random, system_id: int, component_id: int) -> bytes:
    """One well-formed MAVLink 2 frame (right CRC) as ``system_id``/``component_id``: HEARTBEAT "armed, active"
    or RC_CHANNELS with every channel at 1000 us (kill, arm switch off) and RSSI full."""
    from pymavlink.dialects.v20 import common as mavlink

    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.seq = rng.randrange(256)
    if rng.random() < 0.5:
        msg: mavlink.MAVLink_message = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 0,
            mavlink.MAV_STATE_ACTIVE, 3,
        )  # fmt: skip
    else:
        msg = mavlink.MAVLink_rc_channels_message(rng.randrange(1 << 32), 16, *([1000] * 18), 255)
    return bytes(msg.pack(mav))


def _child(spec: list[str]) -> None:
    """python -m tests.flood RATE COUNT SEED HOST:PORT:KIND ...: send, report the count sent on stdout."""
    rate_hz, count, seed = float(spec[0]), int(spec[1]), int(spec[2])
    targets = []
    for t in spec[3:]:
        host, port, kind = t.rsplit(":", 2)
        targets.append(((host, int(port)), kind))
    rng = random.Random(seed)
    pool = {kind: [junk(kind, rng) for _ in range(512)] for _, kind in targets}
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    t0 = time.perf_counter()
    sent = 0
    next_report = 0
    per_batch = max(1, round(rate_hz / 1000.0))
    while sent < count:
        due = t0 + sent / rate_hz
        now = time.perf_counter()
        if due > now:
            time.sleep(min(due - now, 0.001))
            continue
        for _ in range(min(per_batch, count - sent)):
            for addr, kind in targets:
                data = pool[kind][(sent * 7 + 3) % 512]
                with contextlib.suppress(OSError):  # e.g. ICMP port unreachable from an earlier one: go on
                    sock.sendto(data, addr)
            sent += 1
        if sent >= next_report:
            print(sent, flush=True)
            next_report = sent + per_batch * 10
    print(sent, flush=True)


class Flood:
    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self._sent = 0
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._lock:
                self._sent = int(line)

    def sent(self) -> int:
        """Datagrams sent so far to each target."""
        with self._lock:
            return self._sent

    def running(self) -> bool:
        return self.proc.poll() is None

    def wait_sent(self, n: int, timeout_s: float = 30.0) -> None:
        """Block until ``n`` datagrams went to each target (the flood is on); fails after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while self.sent() < n:
            if time.monotonic() > deadline or (not self.running() and self.sent() < n):
                raise AssertionError(f"the flood sent {self.sent()} of {n} datagrams")
            time.sleep(0.001)


@contextmanager
def flood(targets: Sequence[tuple[tuple[str, int], str]], rate_hz: float, count: int, seed: int = 0) -> Iterator[Flood]:
    """Flood each ``(address, kind)`` with ``count`` datagrams at ``rate_hz`` from a child process."""
    for (host, _port), kind in targets:
        if host != "127.0.0.1":
            raise ValueError(f"flood target {host}: loopback (127.0.0.1) only")
        if kind not in KINDS:
            raise ValueError(f"flood kind {kind!r} is not one of {KINDS}")
    args = [str(rate_hz), str(count), str(seed), *(f"{h}:{p}:{k}" for (h, p), k in targets)]
    proc = subprocess.Popen([sys.executable, "-m", "tests.flood", *args], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    f = Flood(proc)
    try:
        yield f
    finally:
        if proc.poll() is None:
            proc.terminate()
        proc.wait(timeout=10)
        if proc.stdout is not None:
            proc.stdout.close()
        f._reader.join(timeout=5)


if __name__ == "__main__":
    _child(sys.argv[1:])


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
