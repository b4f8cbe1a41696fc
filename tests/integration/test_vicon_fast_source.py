"""ViconSource.poll through a real loopback socket: the XYZ fast path gives the samples the plain decoder
would (duplicates in a frame still counted)."""

from __future__ import annotations

import select
import socket
import struct

import pytest

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.vicon import ViconSource, decode_datagram, object_to_sample

pytestmark = pytest.mark.integration


def test_source_poll_same_samples_with_and_without_the_fast_path() -> None:
    """Through a real socket: the XYZ source (fast path) and the same datagrams decoded the old way."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    src = ViconSource(MocapConfig(body="SPERO", latency_s=0.004), sock=rx)
    sent = []
    for frame in range(5):
        items = b"".join(
            struct.pack("<BH", 0, 72)
            + name.ljust(24, b"\0")
            + struct.pack("<6d", 10.0 * frame, -5.5, 1200.0, 0.01 * frame, -0.2, 3.0)
            for name in (b"SPERO", b"SPERO_rotor", b"SPERO")  # a duplicate in the frame
        )
        d = (struct.pack("<IB", frame, 3) + items).ljust(512, b"\0")
        sent.append(d)
        tx.sendto(d, rx.getsockname())
    got: list[object] = []
    for _ in range(50):
        select.select([rx], [], [], 0.1)
        got += src.poll(1_000_000_000)
        if len(got) >= 10:
            break
    capture_ns = 1_000_000_000 - round(MocapConfig(body="SPERO", latency_s=0.004).latency_s * 1e9)
    want = []
    for d in sent:
        dg = decode_datagram(d)
        want += [object_to_sample(o, dg.frame_number, capture_ns) for o in dg.objects[:2]]
    assert [repr(x) for x in got] == [repr(x) for x in want]
    assert src.counters()["duplicate"] == 5
    tx.close()
    src.close()


def test_one_poll_reads_every_queued_datagram() -> None:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    src = ViconSource(MocapConfig(body="SPERO"), sock=rx)
    assert src.poll(0) == []
    for frame in range(3):
        item = struct.pack("<BH", 0, 72) + b"SPERO".ljust(24, b"\0") + struct.pack("<6d", 1.0, 2.0, 3.0, 0, 0, 0.1)
        tx.sendto((struct.pack("<IB", frame, 1) + item).ljust(512, b"\0"), rx.getsockname())
    assert select.select([rx], [], [], 2.0)[0]
    got = src.poll(1)
    assert [s.frame_number for s in got] == [0, 1, 2]
    assert src.counters()["datagrams"] == 3
    assert src.poll(2) == []
    tx.close()
    src.close()
