# Cases for rescale.py under MicroPython: exact mapping, rejection, loss and recovery, the ticks wrap,
# slew limit, and an update() that does not allocate.
import micropython
import rescale
from mputil import expect_equal

PERIOD = 1 << 30

# (rx_min, rx_max, servo_min, servo_max, reverse, pulse_us) -> servo pulse, ns
MAP_TABLE = (
    (1000, 2000, 500, 2500, False, 1000, 500000),
    (1000, 2000, 500, 2500, False, 1500, 1500000),
    (1000, 2000, 500, 2500, False, 2000, 2500000),
    (1000, 2000, 500, 2500, False, 1250, 1000000),
    (1000, 2000, 500, 2500, False, 1333, 1166000),
    (1000, 2000, 500, 2500, False, 900, 500000),  # end-point clamp, low
    (1000, 2000, 500, 2500, False, 2100, 2500000),  # end-point clamp, high
    (1000, 2000, 500, 2500, True, 1000, 2500000),  # reversed
    (1000, 2000, 500, 2500, True, 1250, 2000000),
    (1000, 2000, 500, 2500, True, 2000, 500000),
    (988, 2012, 500, 2500, False, 1000, 523438),  # 523437.5 rounds up
    (988, 2012, 500, 2500, False, 1501, 1501953),  # 1501.953125
    (1100, 1900, 600, 2400, False, 1700, 1950000),
)


def case_map_table():
    for rx_lo, rx_hi, s_lo, s_hi, rev, pulse, want in MAP_TABLE:
        got = rescale.map_pulse_ns(pulse, rx_lo, rx_hi, s_lo, s_hi, rev)
        expect_equal(got, want, f"map {pulse} us on {rx_lo}-{rx_hi} -> {s_lo}-{s_hi} rev={rev}")


def _tracking(now, **kw):
    kw.setdefault("slew_us_per_s", 0)
    r = rescale.Rescaler(now, **kw)
    for _ in range(r.recover_pulses):
        now += 20000
        r.update(now, 1500)
    expect_equal(r.state, rescale.TRACKING, "state after the recovery pulses")
    return r, now


def case_rejects_out_of_window():
    r, now = _tracking(0)
    for bad in (799, 2201, 0, 5000):
        now += 20000
        expect_equal(r.update(now, bad), 1500000, f"output after rejected {bad} us")
    expect_equal(r.rejected, 4, "rejected count")
    expect_equal(r.state, rescale.TRACKING, "state: rejections within the timeout are not a loss")
    now += 20000
    expect_equal(r.update(now, 800), 500000, "800 us is inside the window (clamped to the end point)")
    now += 20000
    expect_equal(r.update(now, 2200), 2500000, "2200 us is inside the window")


def case_rejected_pulses_do_not_keep_signal_alive():
    r, now = _tracking(0, loss_timeout_us=100000)
    for _ in range(6):  # 120 ms of garbage only
        now += 20000
        r.update(now, 3000)
    expect_equal(r.state, rescale.LOST, "only rejected pulses for longer than the timeout")


def case_loss_hold_and_recovery_needs_n_good():
    r, now = _tracking(0, loss_timeout_us=100000, recover_pulses=5)
    now += 20000
    r.update(now, 1750)  # tracked: 2000 us out
    expect_equal(r.out_ns, 2000000, "tracked output")
    now += 100000
    r.update(now, -1)
    expect_equal(r.state, rescale.TRACKING, "exactly the timeout is not yet a loss")
    now += 1000
    expect_equal(r.update(now, -1), 2000000, "hold the last position on loss")
    expect_equal(r.state, rescale.LOST, "state after the timeout")
    expect_equal(r.losses, 1, "loss count")
    for i in range(4):
        now += 20000
        expect_equal(r.update(now, 1250), 2000000, f"still holding after {i + 1} good pulses")
    now += 20000
    r.update(now, 2500)  # a bad pulse breaks the streak
    for i in range(4):
        now += 20000
        r.update(now, 1250)
        expect_equal(r.state, rescale.LOST, f"streak restarted by the bad pulse ({i + 1} good)")
    now += 20000
    expect_equal(r.update(now, 1250), 1000000, "5th consecutive good pulse: tracking again")
    expect_equal(r.state, rescale.TRACKING, "recovered")
    expect_equal(r.recoveries, 1, "recovery count")


def case_recovery_pulses_must_be_consecutive_in_time():
    r, now = _tracking(0, loss_timeout_us=100000, recover_pulses=3)
    now += 200000
    r.update(now, -1)
    expect_equal(r.state, rescale.LOST, "lost")
    for _ in range(5):  # good pulses, but 150 ms apart: never 3 within the timeout of each other
        now += 150000
        r.update(now, 1500)
    expect_equal(r.state, rescale.LOST, "sparse good pulses do not recover the signal")


def case_loss_goes_to_safe_position():
    r, now = _tracking(0, loss_timeout_us=100000, failsafe_hold=False, safe_us=700)
    now += 20000
    r.update(now, 2000)
    now += 150000
    expect_equal(r.update(now, -1), 700000, "safe position on loss")


def case_safe_mode_outputs_safe_from_boot_hold_mode_outputs_nothing():
    r = rescale.Rescaler(0, failsafe_hold=False, safe_us=1200)
    expect_equal(r.update(1000, -1), 1200000, "safe mode before the first signal")
    r = rescale.Rescaler(0, failsafe_hold=True)
    expect_equal(r.update(1000, 1500), 0, "hold mode before acquisition: no pulse")


def case_ticks_wrap_during_loss_stays_lost():
    # The signal is lost just before ticks_us wraps; the loop keeps running (100 ms passes) for more
    # than a whole ticks period. A stored "last good" timestamp compared with ticks_diff would look
    # fresh again once per period; the latched loss must not.
    start = PERIOD - 300000
    r, now = _tracking(start, loss_timeout_us=100000)
    now = (now + 20000) & (PERIOD - 1)
    r.update(now, 2000)
    last_good_tick = now
    held = r.out_ns
    now = (now + 150000) & (PERIOD - 1)
    r.update(now, -1)
    expect_equal(r.state, rescale.LOST, "lost 150 ms after the last good pulse")
    fooled = 0
    for _ in range((PERIOD // 100000) + 20):
        now = (now + 100000) & (PERIOD - 1)
        out = r.update(now, -1)
        if out != held or r.state != rescale.LOST:
            raise AssertionError(f"at tick {now}: state {r.state} out {out}, want LOST holding {held}")
        if 0 <= rescale.ticks_diff(now, last_good_tick) <= 100000:
            fooled += 1
    if fooled == 0:
        raise AssertionError("the scenario never made the stale timestamp look fresh (test is not probing)")


def case_stall_longer_than_half_period_is_a_loss():
    r, now = _tracking(0, loss_timeout_us=100000)
    now = (now + (PERIOD // 2) + 5) & (PERIOD - 1)  # ticks_diff comes out negative
    r.update(now, -1)
    expect_equal(r.state, rescale.LOST, "a negative ticks_diff means nothing is fresh")


def case_slew_limit():
    r, now = _tracking(0, slew_us_per_s=4000)  # tracking at 1500 us
    now += 1000
    r.update(now, 2000)  # target 2500 us: 1000 us away at 4 us/ms
    expect_equal(r.out_ns, 1504000, "first 1 ms step")
    for _ in range(99):
        now += 1000
        r.update(now, -1)
    expect_equal(r.out_ns, 1900000, "after 100 ms at 4000 us/s")
    for _ in range(200):
        now += 1000
        r.update(now, 2000)
    expect_equal(r.out_ns, 2500000, "reaches the target and stops there")
    now += 1000
    r.update(now, 1000)
    expect_equal(r.out_ns, 2496000, "slews down too")


def case_update_does_not_allocate():
    r, now = _tracking(0, slew_us_per_s=4000)
    now += 1000
    micropython.heap_lock()
    try:
        for i in range(200):
            now += 1000
            r.update(now, 1000 + 5 * i if i % 3 else -1)
    finally:
        micropython.heap_unlock()
    expect_equal(r.state, rescale.TRACKING, "still tracking")
