"""firmware_rp2040/rescale.py under CPython: the same pure logic the board runs, imported from its file."""

from __future__ import annotations

import importlib.util
import types
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

pytestmark = pytest.mark.firmware

_PATH = Path(__file__).resolve().parent.parent.parent / "firmware_rp2040" / "rescale.py"


def _load() -> types.ModuleType:
    spec = importlib.util.spec_from_file_location("spero_firmware_rescale", _PATH)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


rescale = _load()
PERIOD = 1 << 30


@pytest.mark.parametrize(
    ("rx", "servo", "reverse", "pulse_us", "want_ns"),
    [
        ((1000, 2000), (500, 2500), False, 1000, 500_000),
        ((1000, 2000), (500, 2500), False, 1500, 1_500_000),
        ((1000, 2000), (500, 2500), False, 2000, 2_500_000),
        ((1000, 2000), (500, 2500), False, 1333, 1_166_000),
        ((1000, 2000), (500, 2500), False, 950, 500_000),
        ((1000, 2000), (500, 2500), False, 2050, 2_500_000),
        ((1000, 2000), (500, 2500), True, 1250, 2_000_000),
        ((988, 2012), (500, 2500), False, 1000, 523_438),
        ((988, 2012), (500, 2500), False, 1501, 1_501_953),
    ],
)
def test_map_table(rx: tuple[int, int], servo: tuple[int, int], reverse: bool, pulse_us: int, want_ns: int) -> None:
    assert rescale.map_pulse_ns(pulse_us, rx[0], rx[1], servo[0], servo[1], reverse) == want_ns


@given(
    rx_min=st.integers(900, 1200),
    rx_span=st.integers(200, 1200),
    servo_min=st.integers(400, 1000),
    servo_span=st.integers(100, 1800),
    pulses=st.lists(st.integers(500, 2600), min_size=2, max_size=20),
)
def test_map_is_monotonic_bounded_and_exact(
    rx_min: int, rx_span: int, servo_min: int, servo_span: int, pulses: list[int]
) -> None:
    rx_max = rx_min + rx_span
    servo_max = servo_min + servo_span
    outs = [rescale.map_pulse_ns(p, rx_min, rx_max, servo_min, servo_max, False) for p in sorted(pulses)]
    assert outs == sorted(outs)
    for p, out in zip(sorted(pulses), outs, strict=True):
        assert servo_min * 1000 <= out <= servo_max * 1000
        clamped = min(max(p, rx_min), rx_max)
        exact_ns = servo_min * 1000 + (clamped - rx_min) * servo_span * 1000 / rx_span
        assert abs(out - exact_ns) <= 0.5
        rev = rescale.map_pulse_ns(p, rx_min, rx_max, servo_min, servo_max, True)
        assert abs((rev - servo_min * 1000) - (servo_max * 1000 - out)) <= 1


@given(a=st.integers(0, PERIOD - 1), delta=st.integers(-(PERIOD // 2), PERIOD // 2 - 1))
def test_ticks_diff_matches_the_rp2040(a: int, delta: int) -> None:
    b = (a + delta) % PERIOD
    assert rescale.ticks_diff(b, a) == delta


def _tracking(now: int, **kw: int | bool) -> tuple[object, int]:
    kw.setdefault("slew_us_per_s", 0)
    r = rescale.Rescaler(now, **kw)
    for _ in range(r.recover_pulses):
        now = (now + 20_000) % PERIOD
        r.update(now, 1500)
    assert r.state == rescale.TRACKING
    return r, now


def test_failsafe_scenario_under_cpython() -> None:
    r, now = _tracking(PERIOD - 100_000, loss_timeout_us=100_000, recover_pulses=3)
    now = (now + 20_000) % PERIOD
    assert r.update(now, 3000) == 1_500_000  # rejected
    assert r.rejected == 1
    for _ in range(20):  # 200 ms without a pulse, across the wrap
        now = (now + 10_000) % PERIOD
        r.update(now, -1)
    assert r.state == rescale.LOST
    assert r.out_ns == 1_500_000  # held
    for expected_state in (rescale.LOST, rescale.LOST, rescale.TRACKING):
        now = (now + 20_000) % PERIOD
        r.update(now, 2000)
        assert r.state == expected_state
    assert r.out_ns == 2_500_000


def test_a_whole_ticks_period_of_loss_stays_lost() -> None:
    r, now = _tracking(0, loss_timeout_us=100_000)
    last_good_tick = now
    now += 200_000
    r.update(now, -1)
    assert r.state == rescale.LOST
    stale_looked_fresh = 0
    for _ in range(PERIOD // 50_000 + 2):
        now = (now + 50_000) % PERIOD  # 50 ms passes; the stale pulse's tick comes round again
        r.update(now, -1)
        assert r.state == rescale.LOST, f"at tick {now}"
        stale_looked_fresh += 0 <= rescale.ticks_diff(now, last_good_tick) <= 100_000
    assert stale_looked_fresh > 0  # the scenario really makes a stored timestamp look fresh


@pytest.mark.parametrize(
    ("override", "names"),
    [
        ({"rx_min_us": 2000}, "RX_MIN_US"),
        ({"servo_max_us": 400}, "SERVO_MAX_US"),
        ({"valid_min_us": 1100}, "VALID_MIN_US"),
        ({"recover_pulses": 0}, "RECOVER_PULSES"),
        ({"loss_timeout_us": 5_000}, "LOSS_TIMEOUT_MS"),
        ({"safe_us": 3000}, "SAFE_US"),
        ({"slew_us_per_s": -1}, "SLEW_US_PER_S"),
    ],
)
def test_bad_calibration_is_named(override: dict[str, int], names: str) -> None:
    with pytest.raises(ValueError, match=names):
        rescale.Rescaler(0, **override)


def test_from_config_rejects_unknown_failsafe() -> None:
    cfg = types.SimpleNamespace(FAILSAFE="drop")
    with pytest.raises(ValueError, match="FAILSAFE"):
        rescale.from_config(cfg, 0)


_SMALL = 1 << 30  # the RP2040 port's small ints are -2**30 .. 2**30-1; anything wider is a heap long int


def _wide_ints(fn: Callable[[], None]) -> list[tuple[str, str, int]]:
    """Run fn() tracing every line of rescale.py; return every int local, `self` attribute or return
    value outside the RP2040's small-int range. (Unnamed temporaries inside one expression are not
    seen; the unix port used by the other tests has 62-bit small ints, so this is the only check.)"""
    import sys

    wide: list[tuple[str, str, int]] = []

    def check(where: str, name: str, value: object) -> None:
        if type(value) is int and not -_SMALL <= value < _SMALL:
            wide.append((where, name, value))

    def local(frame: types.FrameType, event: str, arg: object) -> object:
        where = frame.f_code.co_name
        for name, value in frame.f_locals.items():
            check(where, name, value)
            if name == "self":
                for attr, attr_value in vars(value).items():
                    check(where, "self." + attr, attr_value)
        if event == "return":
            check(where, "<return>", arg)
        return local

    def tracer(frame: types.FrameType, event: str, arg: object) -> object:
        return local if frame.f_code.co_filename == str(_PATH) else None

    sys.settrace(tracer)
    try:
        fn()
    finally:
        sys.settrace(None)
    return wide


def test_arithmetic_stays_in_rp2040_small_ints() -> None:
    def scenario() -> None:
        for failsafe_hold in (True, False):
            r = rescale.Rescaler(
                PERIOD - 7,
                rx_min_us=500,
                rx_max_us=2600,
                servo_min_us=300,
                servo_max_us=2800,
                valid_min_us=1,
                valid_max_us=3000,
                recover_pulses=2,
                loss_timeout_us=10_000_000,
                failsafe_hold=failsafe_hold,
                safe_us=300,
                slew_us_per_s=20_000,
            )
            now = PERIOD - 7
            steps = [1, 999, 50_000, 1_000_000, PERIOD // 2 - 1, PERIOD // 2 + 1, 9_000_000, 20_000_000]
            pulses = [2600, 1, 3000, 500, 2599, -1, 3001, 2**29, 1500]
            for i in range(200):
                now = (now + steps[i % len(steps)]) % PERIOD
                r.update(now, pulses[i % len(pulses)])
                r.rejecting(10_000_000)
        for a, b in ((0, PERIOD - 1), (PERIOD - 1, 0), (PERIOD // 2, 0), (0, PERIOD // 2)):
            rescale.ticks_diff(a, b)

    assert _wide_ints(scenario) == []


def test_the_small_int_audit_can_fail() -> None:
    def wide() -> None:
        rescale.map_pulse_ns(2_000, 1000, 2000, 500, 2500, False)
        rescale.ticks_diff(PERIOD * 3, 0)  # an input no ticks_us() can produce

    assert any(name in ("d", "a", "<return>") for _, name, _ in _wide_ints(wide))
