"""The emulated boards' fast MAVLink 2 codec (sim/px4/common.py) against pymavlink, which it must equal:
the same bytes out of ``fast_pack`` as ``msg.pack``, the same message objects (every attribute, header
included) out of ``fast_parse_datagram`` as a fresh parser's ``parse_buffer``, and None (pymavlink's
turn) for anything it does not handle. Then a board's counters for good and bad datagrams, with and
without the fast path."""

from __future__ import annotations

import math
import os
import random
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sim.px4 import common
from sim.px4 import fc1 as fc1_module
from sim.px4 import fc2 as fc2_module
from sim.px4.common import fast_pack, fast_parse_datagram
from sim.px4.fc1 import Fc1Board
from sim.px4.fc2 import Fc2Board
from sim.px4.params import ParamStore, default_params_path, load_params_file
from sim.px4.quad_plant import static_truth

pytestmark = pytest.mark.unit

# what the boards send, and what the daemon sends them
BOARD_TX = [
    "HEARTBEAT", "TIMESYNC", "ATTITUDE", "LOCAL_POSITION_NED", "SYS_STATUS", "BATTERY_STATUS",
    "GPS_GLOBAL_ORIGIN", "RAW_RPM", "EXTENDED_SYS_STATE", "RC_CHANNELS", "COMMAND_ACK", "STATUSTEXT",
    "PARAM_VALUE", "AUTOPILOT_VERSION",
]  # fmt: skip
BOARD_RX = [
    "ODOMETRY", "COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED", "NAMED_VALUE_FLOAT", "HEARTBEAT", "TIMESYNC",
    "STATUSTEXT", "PARAM_REQUEST_READ", "PARAM_REQUEST_LIST", "PARAM_SET", "SET_GPS_GLOBAL_ORIGIN",
    "VISION_POSITION_ESTIMATE", "ATT_POS_MOCAP",
]  # fmt: skip
CLASSES = {cls.msgname: cls for cls in mavlink.mavlink_map.values()}

_INT_RANGES = {
    "uint8_t": (0, 0xFF), "int8_t": (-0x80, 0x7F), "uint16_t": (0, 0xFFFF), "int16_t": (-0x8000, 0x7FFF),
    "uint32_t": (0, 0xFFFFFFFF), "int32_t": (-0x80000000, 0x7FFFFFFF), "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1), "uint8_t_mavlink_version": (0, 0xFF),
}  # fmt: skip


def _field_specs(cls: type[mavlink.MAVLink_message]) -> list[tuple[str, int]]:
    """(type, array length or 0) per constructor argument (``fieldnames`` order)."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    return [(t, lengths[name]) for name, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)]


def _value(t: str, n: int, draw: Any) -> Any:
    """One argument: ``draw(kind, *args)`` picks it (hypothesis or a seeded Random)."""
    if t == "char":
        return draw("bytes", n or 1)
    if n:
        return [_value(t, 0, draw) for _ in range(n)]
    if t in ("float", "double"):
        return draw("float", t == "float")
    lo, hi = _INT_RANGES[t]
    return draw("int", lo, hi)


def _random_args(cls: type[mavlink.MAVLink_message], rng: random.Random) -> list[Any]:
    def draw(kind: str, *a: Any) -> Any:
        if kind == "bytes":
            return bytes(rng.choice([0, 0, 65, 97, 255]) for _ in range(rng.randint(0, a[0])))
        if kind == "float":
            x = rng.choice([0.0, -0.0, float("nan"), float("inf"), rng.uniform(-1e6, 1e6), 1.5])
            return struct.unpack("<f", struct.pack("<f", x))[0] if a[0] else x
        return rng.choice([a[0], a[1], 0, rng.randint(a[0], a[1])]) if a[0] <= 0 <= a[1] else rng.randint(a[0], a[1])

    return [_value(t, n, draw) for t, n in _field_specs(cls)]


def _mav(sysid: int = 1, comp: int = 1, seq: int = 0) -> mavlink.MAVLink:
    m = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=comp)
    m.seq = seq
    m.robust_parsing = True
    return m


def _state(m: mavlink.MAVLink_message) -> dict[str, str]:
    """Every attribute of a message, header included, as text (so NaN equals NaN)."""
    out = {k: repr(v) for k, v in vars(m).items() if k != "_header"}
    out.update({f"_header.{k}": repr(v) for k, v in vars(m._header).items()})
    return out


def _check_pack(cls: type[mavlink.MAVLink_message], args: list[Any], seq: int) -> bytes:
    ref_msg, fast_msg = cls(*args), cls(*args)
    ref = bytes(ref_msg.pack(_mav(7, 191, seq)))
    got = fast_pack(fast_msg, _mav(7, 191, seq))
    assert got == ref, cls.msgname
    assert _state(fast_msg) == _state(ref_msg), cls.msgname
    return ref


def _check_parse(data: bytes) -> list[mavlink.MAVLink_message] | None:
    fast = fast_parse_datagram(data)
    ref = _mav(9).parse_buffer(data)
    if fast is not None:
        assert ref is not None
        assert [_state(m) for m in fast] == [_state(m) for m in ref]
    return fast


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_every_common_message_packs_and_parses_as_pymavlink(name: str) -> None:
    cls = CLASSES[name]
    rng = random.Random(name)
    for i in range(4):
        frame = _check_pack(cls, _random_args(cls, rng), seq=i * 77)
        assert _check_parse(frame) is not None, name


def _hypothesis_args(data: st.DataObject, cls: type[mavlink.MAVLink_message]) -> list[Any]:
    def draw(kind: str, *a: Any) -> Any:
        if kind == "bytes":
            return data.draw(st.binary(max_size=a[0]))
        if kind == "float":
            return data.draw(st.floats(width=32 if a[0] else 64))
        return data.draw(st.integers(a[0], a[1]))

    return [_value(t, n, draw) for t, n in _field_specs(cls)]


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_datagrams_of_the_boards_traffic_match_pymavlink(data: st.DataObject) -> None:
    """Several frames per datagram (as PX4 and the daemon bundle them), both directions' message types."""
    frames = []
    for _ in range(data.draw(st.integers(1, 6))):
        cls = CLASSES[data.draw(st.sampled_from(BOARD_TX + BOARD_RX))]
        frames.append(_check_pack(cls, _hypothesis_args(data, cls), seq=data.draw(st.integers(0, 255))))
    got = _check_parse(b"".join(frames))
    assert got is not None
    assert len(got) == len(frames)


def _flip_or_cut(data: st.DataObject, raw: bytearray, how: str) -> bytearray:
    """One byte flipped (``how == "flip"``) or the datagram cut short (``"cut"``)."""
    if how == "flip":
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(st.integers(1, 255))
        return raw
    return raw[: data.draw(st.integers(0, len(raw) - 1))]


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_damaged_datagrams_go_to_pymavlink(data: st.DataObject) -> None:
    """A flipped byte, a cut, garbage around the frames: the fast parser declines (or, if the damage left a
    valid datagram, agrees with pymavlink)."""
    frames = []
    for _ in range(data.draw(st.integers(1, 3))):
        cls = CLASSES[data.draw(st.sampled_from(BOARD_RX))]
        frames.append(_check_pack(cls, _hypothesis_args(data, cls), seq=0))
    raw = bytearray(b"".join(frames))
    how = data.draw(st.sampled_from(["flip", "cut", "prefix", "suffix"]))
    if how in ("flip", "cut"):
        raw = _flip_or_cut(data, raw, how)
    elif how == "prefix":
        raw = bytearray(data.draw(st.binary(min_size=1, max_size=20))) + raw
    else:
        raw += data.draw(st.binary(min_size=1, max_size=20))
    got = _check_parse(bytes(raw))
    if how == "cut":
        assert got is None or len(got) < len(frames) or not raw


def test_signed_mavlink1_and_unknown_frames_are_left_to_pymavlink() -> None:
    msg = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    signer = _mav(3)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signed = msg.pack(signer)
    assert fast_parse_datagram(bytes(signed)) is None
    v1 = bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(_mav(3), force_mavlink1=True))
    assert fast_parse_datagram(v1) is None
    unknown = bytearray(bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(_mav(3))))
    unknown[7:10] = (60000).to_bytes(3, "little")  # no such message in common.xml
    assert fast_parse_datagram(bytes(unknown)) is None
    assert fast_parse_datagram(b"") is None


def test_signing_on_packs_with_pymavlink() -> None:
    key = bytes(range(32))
    a, b = _mav(2), _mav(2)
    for m in (a, b):
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.timestamp = 1000
    ref = bytes(mavlink.MAVLink_raw_rpm_message(0, 123.0).pack(a))
    assert fast_pack(mavlink.MAVLink_raw_rpm_message(0, 123.0), b) == ref
    assert ref[2] & 1  # signed: the flag and the signature block
    assert len(ref) == 12 + ref[1] + 13


def _boards() -> tuple[Fc1Board, Fc2Board]:
    return (
        Fc1Board(port=None, params=ParamStore(load_params_file(default_params_path("fc1")))),
        Fc2Board(port=None, params=ParamStore(load_params_file(default_params_path("fc2")))),
    )


def _feed(board: Any, datagrams: list[bytes], preparse_first: int = 0) -> dict[str, Any]:
    """``preparse_first``: that many datagrams are collected and ``preparse``d before the rest are collected."""
    for i, d in enumerate(datagrams):
        if i == preparse_first and i:
            board.preparse()
        board._inbox.append((None, d, ("127.0.0.1", 5000 + i)))
    board.handle_collected(1.0)
    return {
        "rx_count": board.rx_count,
        "rx_bad": board.rx_bad,
        "rx_errors": board.rx_errors,
        "bad_sig": board.rx_bad_signature,
        "texts": list(board.statustexts),
        "mode": board.companion_custom_mode,
        "remote": board._remote,
        "out": list(board._out),
        "fused": board.ekf.counters.fused,
        "drops": dict(board.ekf.counters.drops),
        "packets": board._mav.total_packets_received,
        "bytes": board._mav.total_bytes_received,
    }


def test_a_board_counts_and_handles_the_same_with_and_without_the_fast_parser(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    daemon = _mav(1, 191)

    def frame(msg: mavlink.MAVLink_message) -> bytes:
        b = bytes(msg.pack(daemon))
        daemon.seq = (daemon.seq + 1) & 0xFF
        return b

    nan21 = [float("nan")] * 21
    odo = mavlink.MAVLink_odometry_message(
        10_000, 1, 12, 1.0, 2.0, -0.8, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, nan21, nan21, 0, 2, 100
    )
    good = frame(mavlink.MAVLink_heartbeat_message(18, 8, 0, 5, 4, 3)) + frame(odo)
    text = frame(mavlink.MAVLink_statustext_message(6, b"rotor stopped"))
    nvf = frame(mavlink.MAVLink_named_value_float_message(5, b"rotor_w", 80.0))
    cmd = frame(mavlink.MAVLink_command_long_message(0, 1, 187, 0, 0.5, 0.2, 0.2, 0.0, 0.0, -1.0, 0.0))
    req = frame(mavlink.MAVLink_param_request_read_message(0, 1, b"MAV_TYPE", -1))
    bad_crc = bytearray(nvf)
    bad_crc[-1] ^= 0xFF
    sync = frame(mavlink.MAVLink_timesync_message(0, 123_456))
    datagrams = [good, text + nvf, cmd + req, bytes(bad_crc), good[:-3], b"\x01\x02garbage" + nvf, nvf + b"\xfd\x09"]
    datagrams += [frame(odo), cmd, sync, cmd[:-1], frame(odo)]  # one frame each: read through views
    results = []
    # preparsed: all of them, then only the first few (the rest collected after, as the ODOMETRY after an SPAK)
    for preparse_first in (len(datagrams), 3):
        results.append([_feed(b, datagrams, preparse_first) for b in _boards()])
    monkeypatch.setattr(common, "_USE_VIEWS", False)  # the messages fast_parse_datagram builds
    results.append([_feed(b, datagrams) for b in _boards()])
    monkeypatch.setattr(common, "fast_parse_datagram", lambda data: None)  # and pymavlink's (no views either)
    monkeypatch.setattr(common, "_FAST_CODEC", False)
    results.append([_feed(b, datagrams) for b in _boards()])
    assert results[0] == results[1] == results[2] == results[3]
    fc1 = results[0][0]
    assert fc1["rx_bad"] >= 4
    assert fc1["rx_count"] >= 10
    assert fc1["drops"]["too_fast"] >= 2  # the viewed ODOMETRY reached the estimator (all at one time)
    assert len(fc1["out"]) >= 3  # the viewed DO_SET_ACTUATOR and TIMESYNC were answered
    assert fc1["texts"] == ["rotor stopped"]


TX_FRAMES = {
    "ATTITUDE": common.TX_ATTITUDE,
    "LOCAL_POSITION_NED": common.TX_LOCAL_POSITION_NED,
    "TIMESYNC": common.TX_TIMESYNC,
    "COMMAND_ACK": common.TX_COMMAND_ACK,
    "RAW_RPM": fc1_module._TX_RAW_RPM,
    "SERVO_OUTPUT_RAW": fc1_module._TX_SERVO_OUTPUT_RAW,
    "SYS_STATUS": common.TX_SYS_STATUS,
    "EXTENDED_SYS_STATE": fc2_module._TX_EXTENDED_SYS_STATE,
    "RC_CHANNELS": fc2_module._TX_RC_CHANNELS,
    "POSITION_TARGET_LOCAL_NED": fc2_module._TX_POSITION_TARGET_LOCAL_NED,
    "ATTITUDE_TARGET": fc2_module._TX_ATTITUDE_TARGET,
}


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_tx_frames_equal_pymavlink_pack(data: st.DataObject) -> None:
    name = data.draw(st.sampled_from(sorted(TX_FRAMES)))
    cls = CLASSES[name]
    msg = cls(*_hypothesis_args(data, cls))
    seq = data.draw(st.integers(0, 255))
    wire = []
    for f in cls.ordered_fieldnames:  # arrays flattened, as the struct takes them
        v = getattr(msg, f)
        wire.extend(v if isinstance(v, list) else [v])
    assert TX_FRAMES[name].frame(_mav(7, 1, seq), *wire) == bytes(msg.pack(_mav(7, 1, seq)))


def _session(fast: bool, monkeypatch: pytest.MonkeyPatch, preparse: bool = False) -> list[list[bytes]]:
    """Both boards through arming, commands, streams and one-shot requests; every frame they queue.
    ``preparse``: what each board collected before a step's commands is decoded ahead (``Px4Board.preparse``),
    as the lockstep runner does while it waits for the daemon's SPAK; the step's commands are not."""
    monkeypatch.setattr(common, "_FAST_CODEC", fast)
    boards = _boards()
    daemon = _mav(1, 191)
    out: list[list[bytes]] = [[], []]
    rc = [1500, 1500, 1000, 1500, 1000, 1000, 1000, 1000]
    nan21 = [float("nan")] * 21
    truth = static_truth(0.0, (0.0, 0.0, -0.8), rotor_speed_rad_s=80.0, cb_speeds_rad_s=(300.0, 310.0))
    for i in range(400):
        t = i * 0.01
        for b, board in enumerate(boards):
            if preparse:
                board.preparse()
            sends: list[mavlink.MAVLink_message] = []
            sid = board.system_id
            if i == 1:
                sends.append(mavlink.MAVLink_set_gps_global_origin_message(sid, 423601000, -710942000, 10000))
            if i % 2 == 0:
                sends.append(
                    mavlink.MAVLink_odometry_message(
                        round(t * 1e6), 1, 12, 0.0, 0.1, -0.8, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                        nan21, nan21, 0, 2, 100,
                    )
                )  # fmt: skip
            if i == 30:
                sends.append(mavlink.MAVLink_command_long_message(sid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
                sends.append(mavlink.MAVLink_command_long_message(sid, 1, 511, 0, 339, 20000, 0, 0, 0, 0, 0))
            if i == 50:
                sends.append(mavlink.MAVLink_command_long_message(sid, 1, 512, 0, 30, 0, 0, 0, 0, 0, 0))
                sends.append(mavlink.MAVLink_command_long_message(sid, 1, 512, 0, 32, 0, 0, 0, 0, 0, 0))
            if b == 0 and i > 30:
                sends.append(mavlink.MAVLink_command_long_message(1, 1, 187, 0, 0.5, 0.2, -0.2, 0.0, 0.0, -1.0, 0.0))
            data = b""
            for m in sends:
                data += bytes(m.pack(daemon))
                daemon.seq = (daemon.seq + 1) & 0xFF
            if data:
                board._inbox.append((None, data, ("127.0.0.1", 14550)))
            board.handle_collected(t)
            board.set_rc(rc)
            board.step(t, truth, send=False)
            out[b].extend(board._out)
            board._out.clear()
            # the daemon answers the board's TIMESYNC requests
            for frame in list(out[b][-8:]):
                if frame[7] == 111 and frame[1] > 8:  # TIMESYNC with a ts1 (a request)
                    (req,) = mavlink.MAVLink(None).parse_buffer(frame) or []
                    if req.tc1 == 0:
                        ans = mavlink.MAVLink_timesync_message(req.ts1 + 1, req.ts1).pack(daemon)
                        board._inbox.append((None, bytes(ans), ("127.0.0.1", 14550)))
    for board in boards:
        assert board.armed, board.sent_statustexts
    return out


def test_the_boards_send_the_same_bytes_with_and_without_the_fast_codec(monkeypatch: pytest.MonkeyPatch) -> None:
    fast = _session(True, monkeypatch)
    slow = _session(False, monkeypatch)
    assert fast == slow
    assert _session(True, monkeypatch, preparse=True) == fast  # decoded ahead or at handling: the same
    monkeypatch.setattr(common, "_USE_VIEWS", False)
    assert _session(True, monkeypatch) == fast  # the single-frame ODOMETRY and TIMESYNC as messages, not views
    ids = {f[7] | f[8] << 8 for f in fast[0] + fast[1]}
    assert {30, 32, 77, 111, 339} <= ids  # ATTITUDE, LOCAL_POSITION_NED, COMMAND_ACK, TIMESYNC, RAW_RPM
    assert {1, 36, 245, 65} <= ids  # SYS_STATUS, SERVO_OUTPUT_RAW, EXTENDED_SYS_STATE, RC_CHANNELS


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_every_stream_builder_frames_what_its_message_packs_to(data: st.DataObject) -> None:
    """Each stream's builder, fast (a TxFrame's frame, its wire order written out by hand) and not (a pymavlink
    message, packed at the same sequence number): the same bytes, FC2's setpoint streams included (controlling,
    with NaN parts of the setpoint)."""
    t = data.draw(st.floats(0.0, 5000.0))
    for board in _boards():
        board.set_rc(data.draw(st.lists(st.integers(800, 2200), min_size=1, max_size=20)))
        if isinstance(board, Fc2Board):
            f = st.floats(-1e4, 1e4) | st.just(math.nan)
            board._setpoint = fc2_module.Fc2Setpoint(
                (data.draw(f), data.draw(f), data.draw(f)), (data.draw(f), data.draw(f), data.draw(f)),
                data.draw(f), data.draw(st.floats(-1.0, 1.0)), data.draw(st.floats(-1.0, 1.0)), "position",
            )  # fmt: skip
            board._quad = tuple(data.draw(st.floats(0.0, 1.0)) for _ in range(4))  # type: ignore[assignment]
            board._controlling = lambda: True  # type: ignore[method-assign]
        board._truth = static_truth(0.0, (0.0, 0.0, -0.8), rotor_speed_rad_s=80.0, cb_speeds_rad_s=(300.0, 310.0))
        seq = data.draw(st.integers(0, 255))
        for msg_id, stream in board._streams.items():
            if msg_id in (mavlink.MAVLINK_MSG_ID_TIMESYNC, fc1_module.MSG_ID_RAW_RPM):
                continue  # these change the board (a pending request, frames queued): test_tx_frames_equal above
            board._mav.seq = seq
            fast = stream.build(t)
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(common, "_FAST_CODEC", False)
                slow = stream.build(t)
            if slow is None:
                assert fast is None
                continue
            ref = slow if isinstance(slow, bytes) else bytes(slow.pack(board._mav))
            assert (fast if isinstance(fast, bytes) else fast_pack(fast, board._mav)) == ref, msg_id


def test_collect_split_stamps_only_the_trailing_odometry_the_daemon_counted() -> None:
    """After the daemon's SPAC the board's socket holds the tick's frames, then the arrival's ODOMETRY: the last
    ``n`` datagrams get the arrival time; counts that would take anything but ODOMETRY change nothing."""
    daemon = _mav(1, 191)
    nan21 = [float("nan")] * 21
    odo = bytes(
        mavlink.MAVLink_odometry_message(
            10_000, 1, 12, 1.0, 2.0, -0.8, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, nan21, nan21, 0, 2, 100
        ).pack(daemon)
    )
    held_odo = odo  # the tick's own (held) ODOMETRY looks the same: only the count tells them apart
    hb = bytes(mavlink.MAVLink_heartbeat_message(18, 8, 0, 5, 4, 3).pack(daemon))
    addr = ("127.0.0.1", 5000)
    for board in _boards():
        board._inbox = [(None, held_odo, addr), (None, hb, addr), (None, odo, addr), (None, odo, addr)]
        assert board.collect_split(0.014, 2)
        assert [e[0] for e in board._inbox] == [None, None, 0.014, 0.014]
        board._inbox = [(None, held_odo, addr), (None, hb, addr), (None, odo, addr)]
        before = list(board._inbox)
        assert not board.collect_split(0.014, 2)  # would take the heartbeat
        assert not board.collect_split(0.014, 4)  # more than collected
        assert board._inbox == before
        assert board.collect_split(0.014, 0)
        assert board._inbox == before


def _ignorable(data: st.DataObject) -> bytes:
    """A datagram the boards may count without decoding (one NAMED_VALUE_FLOAT frame), or one close to it: a
    flipped byte, a cut, a second frame, another message, signed, MAVLink 1."""
    nvf = CLASSES["NAMED_VALUE_FLOAT"]
    msg = nvf(*_hypothesis_args(data, nvf))
    sender = _mav(data.draw(st.integers(1, 255)), data.draw(st.integers(0, 255)), data.draw(st.integers(0, 255)))
    how = data.draw(st.sampled_from(["as is", "as is", "flip", "cut", "two", "other", "signed", "v1", "long"]))
    if how == "signed":
        sender.signing.secret_key = bytes(range(32))
        sender.signing.sign_outgoing = True
    if how == "other":
        cls = CLASSES[data.draw(st.sampled_from(BOARD_RX))]
        msg = cls(*_hypothesis_args(data, cls))
    raw = bytearray(msg.pack(sender, force_mavlink1=how == "v1"))
    if how in ("flip", "cut"):
        raw = _flip_or_cut(data, raw, how)
    elif how == "two":
        raw += bytes(nvf(*_hypothesis_args(data, nvf)).pack(sender))
    elif how == "long":  # a payload longer than the message's (a newer dialect's extension), CRC fixed up
        extra = data.draw(st.binary(min_size=1, max_size=8))
        body = bytes(raw[1:-2]) + extra
        body = bytes((body[0] + len(extra),)) + body[1:]
        raw = bytearray(b"\xfd" + body + struct.pack("<H", common._crc(body + bytes((nvf.crc_extra,)))))
    return bytes(raw)


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_a_frame_the_boards_ignore_is_one_pymavlink_would_decode_as_such(data: st.DataObject) -> None:
    """``_ignored_frame`` says yes only for a datagram a fresh pymavlink parser decodes as exactly one message of
    an ignored type with nothing left over, and the fast parser agrees."""
    raw = _ignorable(data)
    if common._ignored_frame(raw):
        parser = _mav(9)
        ref = parser.parse_buffer(raw)
        assert ref is not None
        assert len(ref) == 1
        assert parser.buf_len() == 0
        assert ref[0].get_msgId() in common._IGNORED_IDS
        fast = fast_parse_datagram(raw)
        assert fast is not None
        assert len(fast) == 1
        assert fast[0].get_msgId() in common._IGNORED_IDS


@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_a_board_counts_ignored_frames_as_it_counts_decoded_ones(data: st.DataObject) -> None:
    """The same datagrams, with other traffic between them: the boards' counters, answers and state are the same
    whether the frames they ignore are skipped or decoded and dispatched (each board's dispatch does nothing with
    them: a board that starts handling one fails this)."""
    daemon = _mav(1, 191)
    req = bytes(mavlink.MAVLink_param_request_read_message(0, 0, b"MAV_TYPE", -1).pack(daemon))
    datagrams = [_ignorable(data) for _ in range(data.draw(st.integers(1, 5)))]
    datagrams.insert(data.draw(st.integers(0, len(datagrams))), req)
    preparse_first = data.draw(st.integers(0, len(datagrams)))
    results = []
    for skip in (True, False):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(common, "_SKIP_IGNORED", skip)
            results.append([_feed(b, datagrams, preparse_first) for b in _boards()])
    assert results[0] == results[1]


def test_the_ignored_frames_are_skipped_in_the_boards_traffic() -> None:
    """NAMED_VALUE_FLOAT, as the daemon sends it, is counted without a message object (so the test above
    compares two different paths)."""
    frame = bytes(mavlink.MAVLink_named_value_float_message(5, b"rotor_w", 80.0).pack(_mav(1, 191)))
    assert common._parse_for_board(frame) is common._IGNORED_ONE
    fc1, _fc2 = _boards()
    fc1._inbox.append((None, frame, ("127.0.0.1", 5000)))
    assert fc1.handle_collected(1.0) == 1
    assert fc1.rx_count == 1
    assert fc1._mav.total_packets_received == 1
    assert fc1._mav.total_bytes_received == len(frame)


def test_a_step_that_skips_the_streams_until_one_is_due_sends_what_looking_at_every_stream_sends(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``Px4Board.step`` looks at its streams only from the earliest due time on: the same frames, in the same
    order, as a step that looks at every stream every time (message intervals changed, one-shot requests)."""
    skipping = _session(True, monkeypatch)
    step = common.Px4Board.step

    def every_stream(self: common.Px4Board, now_s: float, truth: Any, *, send: bool = True) -> None:
        self._streams_due_s = -math.inf
        step(self, now_s, truth, send=send)

    monkeypatch.setattr(common.Px4Board, "step", every_stream)
    assert _session(True, monkeypatch) == skipping


def _interval_schedule(every_stream: bool) -> list[list[int]]:
    """FC1 with only its 1 Hz HEARTBEAT on, then TIMESYNC asked at 100 Hz at 0.305 s and off again at 0.45 s, a
    reboot from 0.5 to 0.7 s (before the next HEARTBEAT is due): the message ids it queues per step."""
    board, _ = _boards()
    truth = static_truth(0.0, (0.0, 0.0, -0.8), rotor_speed_rad_s=80.0, cb_speeds_rad_s=(300.0, 310.0))
    for mid in list(board._streams):
        if mid != mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            board._on_set_interval(mid, -1.0, 0.0)
    sent: list[list[int]] = []
    for i in range(150):
        t = i * 0.01
        if i == 30:
            board._on_set_interval(mavlink.MAVLINK_MSG_ID_TIMESYNC, 10_000.0, t + 0.005)
        if i == 45:
            board._on_set_interval(mavlink.MAVLINK_MSG_ID_TIMESYNC, -1.0, t)
        if i == 50:
            board.reboot(t, 0.2)
        if every_stream:
            board._streams_due_s = -math.inf
        board.step(t, truth, send=False)
        sent.append([f[7] | f[8] << 8 for f in board._out])
        board._out.clear()
    return sent


def test_streams_skipped_until_due_follow_interval_changes_and_reboots() -> None:
    sent = _interval_schedule(every_stream=False)
    assert sent == _interval_schedule(every_stream=True)
    timesync = [i for i, ids in enumerate(sent) if mavlink.MAVLINK_MSG_ID_TIMESYNC in ids]
    assert timesync[:14] == list(range(31, 45))  # off at 0.45 s
    assert timesync[14] == 70  # at its boot rate from the boot on, with every stream
    assert sent[69] == []
    assert mavlink.MAVLINK_MSG_ID_HEARTBEAT in sent[70]


VIEWED = sorted(CLASSES[mavlink.mavlink_map[i].msgname].msgname for i in common._VIEW_IDS)


def _viewable(data: st.DataObject) -> tuple[bytes, str]:
    """A datagram of one frame of a viewed type from any sender, or one close to it: a flipped byte, a cut, a
    second frame, signed, MAVLink 1, a longer payload (a newer dialect's extension), another type."""
    name = data.draw(st.sampled_from([*VIEWED, "SET_POSITION_TARGET_LOCAL_NED", "NAMED_VALUE_FLOAT"]))
    cls = CLASSES[name]
    sender = _mav(data.draw(st.integers(0, 255)), data.draw(st.integers(0, 255)), data.draw(st.integers(0, 255)))
    how = data.draw(st.sampled_from(["as is", "as is", "as is", "flip", "cut", "two", "signed", "v1", "long"]))
    if how == "v1" and cls.id > 255:  # no MAVLink 1 frame for it
        how = "signed"
    if how == "signed":
        sender.signing.secret_key = bytes(range(32))
        sender.signing.sign_outgoing = True
    raw = bytearray(cls(*_hypothesis_args(data, cls)).pack(sender, force_mavlink1=how == "v1"))
    if how in ("flip", "cut"):
        raw = _flip_or_cut(data, raw, how)
    elif how == "two":
        raw += bytes(cls(*_hypothesis_args(data, cls)).pack(sender))
    elif how == "long":
        extra = data.draw(st.binary(min_size=1, max_size=8))
        body = bytes(raw[1:-2]) + extra
        body = bytes((body[0] + len(extra),)) + body[1:]
        raw = bytearray(b"\xfd" + body + struct.pack("<H", common._crc(body + bytes((cls.crc_extra,)))))
    return bytes(raw), how


def view_size(raw: bytes) -> int:
    return int(mavlink.mavlink_map[raw[7] | raw[8] << 8 | raw[9] << 16].unpacker.size)


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_a_viewed_frame_reads_as_the_message_pymavlink_decodes(data: st.DataObject) -> None:
    """``_parse_for_board`` gives a view only for a datagram pymavlink decodes as exactly that one message, and
    the view's fields (arrays as tuples), id, type and sender are the message's; anything else is what
    ``fast_parse_datagram`` says (so pymavlink's, as the tests above check)."""
    raw, how = _viewable(data)
    got = common._parse_for_board(raw)
    if got is None or not isinstance(got[0], common._WireView):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(common, "_USE_VIEWS", False)
            again = common._parse_for_board(raw)
        assert (got is None) == (again is None)
        if got is not None and again is not None and got is not common._IGNORED_ONE:
            assert [_state(m) for m in got] == [_state(m) for m in again]
        return
    # nothing cut, doubled, signed or v1; "long" only within the type's payload (the daemon's trimmed zeros)
    assert how in ("as is", "flip") or (how == "long" and raw[1] <= view_size(raw))
    parser = _mav(9)
    ref = parser.parse_buffer(raw)
    assert ref is not None
    assert len(ref) == 1
    assert parser.buf_len() == 0
    (view,) = got
    (msg,) = ref
    assert msg.get_msgId() in common._VIEW_IDS
    for name in msg.get_fieldnames():
        want = getattr(msg, name)
        have = getattr(view, name)
        if isinstance(want, list):
            assert isinstance(have, tuple)
            have = list(have)
        assert repr(have) == repr(want), name  # NaN equals NaN; the same type (int, float)
    assert (view.get_msgId(), view.get_type(), view.get_srcSystem(), view.get_srcComponent()) == (
        msg.get_msgId(), msg.get_type(), msg.get_srcSystem(), msg.get_srcComponent(),
    )  # fmt: skip


def test_the_daemons_per_tick_frames_are_viewed() -> None:
    """ODOMETRY, COMMAND_LONG and TIMESYNC alone in a datagram, as the daemon sends them, become views (so the
    board tests above compare two paths), trimmed payloads included; the view refuses a type with char fields."""
    daemon = _mav(1, 191)
    nan21 = [float("nan")] * 21
    for msg in (
        mavlink.MAVLink_odometry_message(1, 1, 12, 1.0, 2.0, -0.8, [1.0, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan21, nan21),
        mavlink.MAVLink_command_long_message(1, 1, 187, 0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        mavlink.MAVLink_timesync_message(0, 5),
    ):
        raw = bytes(msg.pack(daemon))
        assert raw[1] < msg.unpacker.size  # the trailing zeros cut
        got = common._parse_for_board(raw)
        assert got is not None
        assert isinstance(got[0], common._WireView)
        assert got[0].get_type() == msg.get_type()
    with pytest.raises(ValueError, match="char"):
        common._view_class(mavlink.MAVLink_statustext_message)
