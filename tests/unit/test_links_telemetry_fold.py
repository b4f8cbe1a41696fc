"""``FcTelemetry.update``'s table of folds (one dict lookup per message) and ``accepts`` against the chain of
kind tests they replaced (kept here, as it was, as the reference): over random sequences of messages of every
kind it reads and others, from this FC and other systems or components, duck-typed ones without the sender
methods, and malformed ones (a missing or non-numeric field), the same state, return values and exceptions."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.core.states import VtolMode
from spero_onboard.links.telemetry import (
    MAV_MODE_FLAG_SAFETY_ARMED,
    RPM_TO_RAD_S,
    Attitude,
    Battery,
    CommandAck,
    ExtendedSysState,
    FcHeartbeat,
    FcTelemetry,
    LocalPositionNed,
    RcChannels,
    RpmSample,
)

pytestmark = pytest.mark.unit


def _accepts(self: FcTelemetry, msg: Any) -> bool:
    src = msg.get_srcSystem() if hasattr(msg, "get_srcSystem") else self.system_id
    comp = msg.get_srcComponent() if hasattr(msg, "get_srcComponent") else self.component_id
    return bool(src == self.system_id and comp == self.component_id)


def _update(self: FcTelemetry, msg: Any, now_ns: int) -> str:  # the reference, verbatim
    kind = str(msg.get_type())
    if not _accepts(self, msg):
        src = msg.get_srcSystem() if hasattr(msg, "get_srcSystem") else self.system_id
        if src != self.system_id:
            self.ignored_other_system += 1
        else:
            self.ignored_other_component += 1
        return kind
    self.messages += 1
    if kind == "HEARTBEAT":
        if int(getattr(msg, "autopilot", 0)) == 8 and int(getattr(msg, "type", 0)) == 18:
            return kind
        self.heartbeat = FcHeartbeat(
            armed=bool(int(msg.base_mode) & MAV_MODE_FLAG_SAFETY_ARMED),
            type=int(msg.type),
            autopilot=int(msg.autopilot),
            custom_mode=int(msg.custom_mode),
            system_status=int(msg.system_status),
            t_ns=now_ns,
        )
    elif kind == "RC_CHANNELS":
        chans = tuple(int(getattr(msg, f"chan{i}_raw")) for i in range(1, 19))
        self.rc = RcChannels(chans, int(msg.chancount), int(msg.rssi), now_ns)
        self._boot(int(msg.time_boot_ms))
    elif kind == "EXTENDED_SYS_STATE":
        try:
            vtol = VtolMode(int(msg.vtol_state))
        except ValueError:
            vtol = VtolMode.UNDEFINED
        self.ext_state = ExtendedSysState(vtol, int(msg.landed_state), now_ns)
    elif kind == "LOCAL_POSITION_NED":
        self.local_position = LocalPositionNed(
            (float(msg.x), float(msg.y), float(msg.z)),
            (float(msg.vx), float(msg.vy), float(msg.vz)),
            int(msg.time_boot_ms),
            now_ns,
        )
        self._boot(int(msg.time_boot_ms))
    elif kind == "ATTITUDE":
        self.attitude = Attitude(
            float(msg.roll),
            float(msg.pitch),
            float(msg.yaw),
            (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)),
            now_ns,
        )
        self._boot(int(msg.time_boot_ms))
    elif kind == "BATTERY_STATUS":
        cells = [int(v) for v in msg.voltages if int(v) != 65535]
        volts = sum(cells) / 1000.0 if cells else math.nan
        self.battery = Battery(volts, int(msg.battery_remaining), now_ns)
    elif kind == "SYS_STATUS":
        mv = int(msg.voltage_battery)
        if self.battery is None or math.isnan(self.battery.voltage_v) or mv != 65535:
            volts = mv / 1000.0 if mv not in (0, 65535) else math.nan
            self.battery = Battery(volts, int(msg.battery_remaining), now_ns)
    elif kind == "RAW_RPM":
        self.rpm[int(msg.index)] = RpmSample(float(msg.frequency) * RPM_TO_RAD_S, now_ns)
    elif kind == "PARAM_VALUE":
        name = msg.param_id
        if isinstance(name, bytes):
            name = name.decode("ascii", "replace")
        self.params[str(name).rstrip("\x00")] = float(msg.param_value)
    elif kind == "GPS_GLOBAL_ORIGIN":
        self.origin_echoes += 1
        self.last_origin_ns = now_ns
    elif kind == "COMMAND_ACK":
        self.acks.append(CommandAck(int(msg.command), int(msg.result), now_ns))
        del self.acks[:-32]
    elif kind == "STATUSTEXT":
        text = msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else str(msg.text)
        self.statustexts.append(text.rstrip("\x00"))
        del self.statustexts[:-32]
    return kind


class _Msg:
    """A duck-typed message: ``get_type``, the sender methods (unless ``anonymous``), the given attributes."""

    def __init__(self, kind: str, src: int, comp: int, anonymous: bool, attrs: dict[str, Any]) -> None:
        self._kind, self._src, self._comp = kind, src, comp
        if not anonymous:
            self.get_srcSystem = lambda: self._src
            self.get_srcComponent = lambda: self._comp
        for k, v in attrs.items():
            setattr(self, k, v)

    def get_type(self) -> str:
        return self._kind


_NUM = st.one_of(st.integers(0, 70000), st.floats(allow_nan=True, allow_infinity=False, width=32))
_FIELDS: dict[str, list[str]] = {
    "HEARTBEAT": ["type", "autopilot", "base_mode", "custom_mode", "system_status"],
    "RC_CHANNELS": [*(f"chan{i}_raw" for i in range(1, 19)), "chancount", "rssi", "time_boot_ms"],
    "EXTENDED_SYS_STATE": ["vtol_state", "landed_state"],
    "LOCAL_POSITION_NED": ["x", "y", "z", "vx", "vy", "vz", "time_boot_ms"],
    "ATTITUDE": ["roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed", "time_boot_ms"],
    "BATTERY_STATUS": ["battery_remaining"],
    "SYS_STATUS": ["voltage_battery", "battery_remaining"],
    "RAW_RPM": ["index", "frequency"],
    "PARAM_VALUE": ["param_value"],
    "GPS_GLOBAL_ORIGIN": [],
    "COMMAND_ACK": ["command", "result"],
    "STATUSTEXT": [],
    "SERVO_OUTPUT_RAW": ["port"],
    "TIMESYNC": ["tc1", "ts1"],
}


@st.composite
def _messages(draw: st.DrawFn) -> _Msg:
    kind = draw(st.sampled_from(sorted(_FIELDS)))
    attrs: dict[str, Any] = {}
    small = st.integers(0, 20)
    for name in _FIELDS[kind]:
        attrs[name] = draw(small if name in ("type", "autopilot", "vtol_state", "index") else _NUM)
    if kind == "HEARTBEAT" and draw(st.booleans()):
        attrs["type"], attrs["autopilot"] = 18, 8  # another onboard controller
    if kind == "BATTERY_STATUS":
        attrs["voltages"] = draw(st.lists(st.sampled_from([65535, 0, 3700, 4200]), max_size=10))
    if kind == "PARAM_VALUE":
        attrs["param_id"] = draw(st.sampled_from([b"MPC_XY_P\x00\x00", "NAV_DLL_ACT", b"\xff\x00"]))
    if kind == "STATUSTEXT":
        attrs["text"] = draw(st.sampled_from([b"hello\x00\x00", "plain", b"\xc3("]))
    if _FIELDS[kind] and draw(st.integers(0, 9)) == 0:  # malformed: a field missing or not a number
        victim = draw(st.sampled_from(_FIELDS[kind]))
        if draw(st.booleans()):
            del attrs[victim]
        else:
            attrs[victim] = "x"
    return _Msg(
        kind,
        draw(st.sampled_from([1, 1, 1, 2])),
        draw(st.sampled_from([1, 1, 1, 191])),
        draw(st.integers(0, 9)) == 0,
        attrs,
    )


def _state(t: FcTelemetry) -> str:
    return repr([getattr(t, f.name) for f in fields(t)])  # NaN-safe: the values' text


def _run(t: FcTelemetry, step: Any, msgs: list[_Msg]) -> list[object]:
    got: list[object] = []
    for i, m in enumerate(msgs):
        try:
            got.append(step(t, m, 1_000_000 * i))
        except Exception as exc:  # the same exception type at the same message
            got.append(type(exc))
        got.append(_state(t))
    return got


def _rc(**bad: Any) -> _Msg:
    attrs: dict[str, Any] = dict.fromkeys(_FIELDS["RC_CHANNELS"], 1500)
    for name, value in bad.items():
        if value is None:
            del attrs[name]
        else:
            attrs[name] = value
    return _Msg("RC_CHANNELS", 1, 1, False, attrs)


@pytest.mark.parametrize(
    "msg",
    [
        _rc(chan1_raw=math.nan, chan2_raw=None),  # the reference raises ValueError (channel 1) before channel 2
        _rc(chan1_raw=None, chan2_raw="x"),
        _rc(chan3_raw="x", chan18_raw=None),
        _rc(chan17_raw=math.inf),
    ],
)
def test_a_message_with_two_bad_channels_raises_what_the_reference_raises(msg: _Msg) -> None:
    """Found by the property test below (2026-12-18): the fold read all 18 channels before converting any, so a
    missing channel was reported before a NaN in an earlier one; both are bad input, but the error named
    should be the first bad field's, as the chain named it."""
    assert _run(FcTelemetry(1), FcTelemetry.update, [msg]) == _run(FcTelemetry(1), _update, [msg])


@settings(max_examples=300, deadline=None)
@given(st.lists(_messages(), min_size=1, max_size=40))
def test_the_fold_table_is_the_chain_of_kind_tests(msgs: list[_Msg]) -> None:
    assert _run(FcTelemetry(1), FcTelemetry.update, msgs) == _run(FcTelemetry(1), _update, msgs)
    t = FcTelemetry(1)
    assert [t.accepts(m) for m in msgs] == [_accepts(t, m) for m in msgs]
