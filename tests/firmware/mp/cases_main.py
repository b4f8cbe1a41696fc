# Cases for main.py: the whole loop on fake hardware in virtual time. Exact servo pulses end to end,
# failsafe through the loop, the ticks wrap during a loss, the watchdog (from boot, before the servo is
# driven; fed during signal loss, not fed when the loop stalls or fails), the development-mode escape
# (servo stopped, then the watchdog) and the LEDs.
import time

import machine
import main
import rescale
import rp2
import rxsim
from mputil import expect_equal, make_cfg

RX = 1
SERVO = 4
RED, GREEN, BLUE = 17, 16, 25


def _app(**overrides):
    overrides.setdefault("SLEW_US_PER_S", 0)
    overrides.setdefault("DEV_WINDOW_MS", 100)
    cfg = make_cfg(**overrides)
    return main.run(cfg, passes=0)  # built, not yet looping


def _end_to_end(backend):
    app = _app(PULSE_BACKEND=backend)
    tx = rxsim.PulseTrain(RX, 1500, first_at_us=2000)
    main.loop(app, 120)  # 5 recovery pulses and more
    expect_equal(app.rescaler.state, rescale.TRACKING, "acquired")
    pwm = machine.pwm(SERVO)
    expect_equal(pwm.freq(), 50, "servo PWM frequency")
    for pulse, want_ns in ((1000, 500000), (2000, 2500000), (1250, 1000000), (1777, 2054000), (2150, 2500000)):
        tx.width_us = pulse
        main.loop(app, 45)
        expect_equal(pwm.duty_ns(), want_ns, f"{backend}: servo pulse for a {pulse} us receiver pulse")
    expect_equal(app.errors, 0, "loop errors")


def case_end_to_end_pio():
    _end_to_end("pio")


def case_end_to_end_irq():
    _end_to_end("irq")


def case_rejected_pulses_leave_output_and_light_yellow():
    app = _app(PULSE_BACKEND="irq")
    tx = rxsim.PulseTrain(RX, 1500, first_at_us=2000)
    main.loop(app, 200)
    tx.width_us = 2600
    main.loop(app, 60)
    expect_equal(machine.pwm(SERVO).duty_ns(), 1500000, "output after out-of-window pulses")
    expect_equal(app.rescaler.rejected >= 2, True, "rejections counted")
    expect_equal((machine.level(RED), machine.level(GREEN)), (0, 0), "red + green lit (active low)")


def case_loss_hold_then_recover_through_the_loop():
    app = _app(PULSE_BACKEND="pio", LOSS_TIMEOUT_MS=100)
    tx = rxsim.PulseTrain(RX, 1750, first_at_us=2000)
    main.loop(app, 200)
    expect_equal(machine.pwm(SERVO).duty_ns(), 2000000, "tracking")
    tx.width_us = None
    main.loop(app, 500)
    expect_equal(app.rescaler.state, rescale.LOST, "lost")
    expect_equal(machine.pwm(SERVO).duty_ns(), 2000000, "held")
    tx.width_us = 1250
    main.loop(app, 19 * 4)  # 4 frames: not yet N = 5
    expect_equal(app.rescaler.state, rescale.LOST, "4 good pulses are not enough")
    main.loop(app, 40)
    expect_equal(app.rescaler.state, rescale.TRACKING, "recovered")
    expect_equal(machine.pwm(SERVO).duty_ns(), 1000000, "follows again")


def case_loss_to_safe_position_is_slew_limited():
    app = _app(PULSE_BACKEND="irq", FAILSAFE="safe", SAFE_US=1500, SLEW_US_PER_S=2000, LOSS_TIMEOUT_MS=100)
    tx = rxsim.PulseTrain(RX, 2000, first_at_us=2000)
    main.loop(app, 2000)
    expect_equal(machine.pwm(SERVO).duty_ns(), 2500000, "at the end point")
    tx.width_us = None
    main.loop(app, 2000)
    expect_equal(machine.pwm(SERVO).duty_ns(), 1500000, "safe position reached")
    hist = machine.pwm(SERVO).history
    worst = 0
    for i in range(1, len(hist)):
        dt = hist[i][0] - hist[i - 1][0]
        step = abs(hist[i][1] - hist[i - 1][1])
        if hist[i - 1][1] and step * 1000 > (2000 * 1000 + 50) * dt:  # >2000 us/s (+rounding)
            worst = max(worst, step)
    expect_equal(worst, 0, "largest output step over the slew limit (ns)")


def case_ticks_wrap_during_loss_through_the_loop():
    time.set_now((1 << 30) - 400000)  # lose the signal ~200 ms before ticks_us wraps
    app = _app(PULSE_BACKEND="pio", LOSS_TIMEOUT_MS=100)
    tx = rxsim.PulseTrain(RX, 1250, first_at_us=time.now() + 2000)
    main.loop(app, 150)
    expect_equal(app.rescaler.state, rescale.TRACKING, "tracking before the wrap")
    tx.width_us = None
    main.loop(app, 150)
    expect_equal(app.rescaler.state, rescale.LOST, "lost before the wrap")
    if time.now() >= (1 << 30):
        raise AssertionError("the loss came after the wrap: the case does not probe the wrap")
    for _ in range(30):  # 1.5 s more of loss, with the wrap in the middle
        main.loop(app, 50)
        expect_equal(app.rescaler.state, rescale.LOST, f"state at tick {time.ticks_us()}")
    if time.now() < (1 << 30):
        raise AssertionError("the clock did not pass the wrap")
    expect_equal(app.rescaler.losses, 1, "exactly one loss")
    expect_equal(machine.pwm(SERVO).duty_ns(), 1000000, "held through the wrap")


def case_watchdog_fed_during_signal_loss():
    app = _app(PULSE_BACKEND="irq", DEV=False, DEV_WINDOW_MS=200, WDT_TIMEOUT_MS=500)
    main.loop(app, 5000)  # 5 s, never a pulse
    wdt = machine.wdt()
    if wdt is None:
        raise AssertionError("no watchdog started after the development window")
    expect_equal(app.rescaler.state, rescale.ACQUIRING, "never acquired")
    expect_equal(wdt.feeds >= 4700, True, f"fed on every pass ({wdt.feeds} feeds)")
    expect_equal(wdt.max_gap_us <= 2000, True, f"largest gap between feeds {wdt.max_gap_us} us")
    tx = rxsim.PulseTrain(RX, 1500, first_at_us=time.now() + 1000)
    main.loop(app, 300)
    tx.width_us = None
    main.loop(app, 3000)  # lost after tracking: still fed
    expect_equal(app.rescaler.state, rescale.LOST, "lost")
    expect_equal(wdt.max_gap_us <= 2000, True, "still fed during the loss")
    expect_equal(wdt.expired_at_us, -1, "never expired")


def _armed(timeout_ms):
    app = _app(PULSE_BACKEND="irq", DEV=False, DEV_WINDOW_MS=100, WDT_TIMEOUT_MS=timeout_ms)
    rxsim.PulseTrain(RX, 1500, first_at_us=2000)
    main.loop(app, 300)
    wdt = machine.wdt()
    if wdt is None:
        raise AssertionError("no watchdog")
    return app, wdt


def case_watchdog_not_fed_when_loop_stalls():
    app, wdt = _armed(400)

    def hung_read():
        while True:  # a peripheral call that never returns
            time.sleep_us(100)

    app.reader.read = hung_read
    last_feed = wdt.last_feed_us
    try:
        main.loop(app, 100)
    except machine.WatchdogReset:
        pass
    else:
        raise AssertionError("the loop stalled but the watchdog did not fire")
    expect_equal(wdt.expired_at_us, last_feed + 400000, "reset one timeout after the last feed")


def case_watchdog_not_fed_when_every_pass_fails():
    app, _wdt = _armed(300)

    def broken_read():
        raise OSError(5)

    app.reader.read = broken_read
    try:
        main.loop(app, 1000)
    except machine.WatchdogReset:
        pass
    else:
        raise AssertionError("every pass failed but the watchdog kept being fed")
    expect_equal(app.errors >= 250, True, f"failing passes counted ({app.errors})")


def case_one_failed_pass_does_not_stop_the_loop():
    app, wdt = _armed(300)
    real = app.reader.read
    calls = [0]

    def flaky_read():
        calls[0] += 1
        if calls[0] == 3:
            raise OSError(5)
        return real()

    app.reader.read = flaky_read
    main.loop(app, 1000)
    expect_equal(app.errors, 1, "one error counted")
    expect_equal(wdt.expired_at_us, -1, "watchdog kept")


def case_dev_flag_never_starts_watchdog_nor_drives_the_servo():
    cfg = make_cfg(PULSE_BACKEND="irq", DEV=True)
    rxsim.PulseTrain(RX, 1500, first_at_us=2000)
    expect_equal(main.run(cfg, passes=5000), None, "no App in development mode")
    time.sleep_us(20 * 1000 * 1000)  # 20 s at the REPL: nothing resets the board
    expect_equal(machine.wdt(), None, "no watchdog in development mode")
    expect_equal(machine.pwm(SERVO), None, "the servo is not driven in development mode")
    expect_equal(machine.level(BLUE), 0, "blue LED on (active low)")


def _watchdog_before_the_servo(failsafe):
    app = _app(PULSE_BACKEND="irq", DEV=False, DEV_WINDOW_MS=3000, FAILSAFE=failsafe)
    wdt = machine.wdt()
    if wdt is None:
        raise AssertionError("no watchdog at boot")
    pwm = machine.pwm(SERVO)
    expect_equal(wdt.started_us <= pwm.created_us, True, "watchdog started before the servo PWM")
    if failsafe == "safe":
        expect_equal(pwm.duty_ns(), 1500000, "SAFE_US from power-up, under the watchdog")
    main.loop(app, 100)
    expect_equal(wdt.feeds, 100, "fed from the first pass")


def case_watchdog_runs_from_boot_before_the_servo_is_driven_hold():
    _watchdog_before_the_servo("hold")


def case_watchdog_runs_from_boot_before_the_servo_is_driven_safe():
    _watchdog_before_the_servo("safe")  # SAFE_US is sent from power-up


def case_a_hang_in_the_first_pass_is_reset():
    """Before: the watchdog started DEV_WINDOW_MS (3 s) after boot, so a hang in the first seconds was
    never reset and the servo kept its last pulse."""
    app = _app(PULSE_BACKEND="irq", DEV=False, DEV_WINDOW_MS=3000, WDT_TIMEOUT_MS=500)

    def hung_read():
        for _ in range(100000):  # 10 s of virtual time at most: long enough to tell
            time.sleep_us(100)
        raise AssertionError("a hang in the first pass was never reset")

    app.reader.read = hung_read
    try:
        main.loop(app, 1)
    except machine.WatchdogReset:
        pass
    else:
        raise AssertionError("the loop returned")
    expect_equal(machine.wdt().expired_at_us, machine.wdt().started_us + 500000, "reset one timeout after boot")


def case_bootsel_in_window_stops_the_servo_then_the_watchdog():
    app = _app(PULSE_BACKEND="irq", DEV=False, DEV_WINDOW_MS=1000)
    rxsim.PulseTrain(RX, 1500, first_at_us=2000)
    main.loop(app, 300)
    pwm, wdt = machine.pwm(SERVO), machine.wdt()
    expect_equal(pwm.duty_ns(), 1500000, "driven before BOOT")
    rp2.set_bootsel(True)
    main.loop(app, 100)
    rp2.set_bootsel(False)
    expect_equal(app.dev, True, "development mode")
    expect_equal(pwm.stopped_at_us >= 0, True, "servo PWM stopped")
    expect_equal(0 <= pwm.stopped_at_us <= wdt.disabled_at_us, True, "the servo stops before the watchdog")
    expect_equal(wdt.enabled, False, "watchdog off")
    returned = main.loop(app, 3000)  # the loop has ended: main.py returns to the REPL
    expect_equal(returned is app, True, "loop returns the app")
    time.sleep_us(20 * 1000 * 1000)  # 20 s at the REPL (mpremote): no reset
    expect_equal(wdt.expired_at_us, -1, "never expired")
    expect_equal(machine.level(BLUE), 0, "blue LED on")


def case_bootsel_after_window_is_ignored():
    app = _app(PULSE_BACKEND="irq", DEV=False, DEV_WINDOW_MS=200)
    main.loop(app, 400)
    rp2.set_bootsel(True)
    main.loop(app, 100)
    if machine.wdt() is None or not machine.wdt().enabled:
        raise AssertionError("watchdog not running after the window")
    expect_equal(app.dev, False, "pressing BOOT later changes nothing")


def case_leds_follow_state():
    app = _app(PULSE_BACKEND="irq", DEV=False, DEV_WINDOW_MS=100, LOSS_TIMEOUT_MS=100)
    main.loop(app, 50)
    reds = set()
    for _ in range(40):
        main.loop(app, 25)
        reds.add(machine.level(RED))
    expect_equal(reds, {0, 1}, "red blinks while acquiring")
    expect_equal(machine.level(GREEN), 1, "green off while acquiring")
    tx = rxsim.PulseTrain(RX, 1500, first_at_us=time.now() + 1000)
    main.loop(app, 1500)  # past the last rejection window too
    expect_equal((machine.level(RED), machine.level(GREEN), machine.level(BLUE)), (1, 0, 1), "green only")
    tx.width_us = None
    main.loop(app, 200)
    reds = set()
    for _ in range(40):
        main.loop(app, 25)
        reds.add(machine.level(RED))
        expect_equal(machine.level(GREEN), 1, "green off when lost")
    expect_equal(reds, {0, 1}, "red blinks when lost")


def case_calibrate_helpers():
    import calibrate

    cfg = make_cfg(PULSE_BACKEND="pio")
    tx = rxsim.PulseTrain(RX, None, first_at_us=3000)
    tx.queue.extend([1012] * 25 + [1988] * 25 + [1500] * 60)
    seconds = calibrate.receiver(3, cfg)
    expect_equal(len(seconds), 3, "one line per second")
    expect_equal(seconds[0][1:3], (1012, 1988), "first second: min and max of the receiver travel")
    expect_equal(seconds[2][1:], (1500, 1500, 1500), "third second: centred")
    pwm = calibrate.servo(2410, cfg)
    expect_equal((pwm.freq(), pwm.duty_ns()), (50, 2410000), "servo held at the requested pulse")
    try:
        calibrate.servo(3000, cfg)
    except ValueError:
        pass
    else:
        raise AssertionError("an out-of-range calibration pulse was accepted")


def case_bad_config_is_reported_and_does_not_drive_the_servo():
    cfg = make_cfg(SERVO_MIN_US=2600, SERVO_MAX_US=2500)
    app = main.run(cfg, passes=100)
    expect_equal(app, None, "no App from a bad config")
    expect_equal(machine.pwm(SERVO), None, "servo PWM never started")
    expect_equal(machine.wdt(), None, "watchdog never started")
    blues = set()
    for _ in range(20):
        main.config_error(cfg, "again", passes=5)
        blues.add(machine.level(BLUE))
    expect_equal(blues, {0, 1}, "blue blinks with red")
    for bad in ({"FAILSAFE": "drop"}, {"PULSE_BACKEND": "adc"}, {"WDT_TIMEOUT_MS": 9000}, {"SERVO_PIN": 31},
                {"SERVO_FREQ_HZ": 5000}):  # fmt: skip
        cfg = make_cfg(**bad)
        expect_equal(main.run(cfg, passes=1), None, f"bad {bad} rejected")
        expect_equal(machine.pwm(SERVO), None, f"{bad}: servo PWM never started")
        expect_equal(machine.wdt(), None, f"{bad}: no watchdog (mpremote can fix config.py)")


def _steady_passes_do_not_allocate(backend):
    import micropython

    app = _app(PULSE_BACKEND=backend, DEV=False, DEV_WINDOW_MS=100)
    rxsim.PulseTrain(RX, 1600, first_at_us=2000)
    main.loop(app, 400)  # acquired, output settled, watchdog armed
    if machine.wdt() is None or app.rescaler.state != rescale.TRACKING:
        raise AssertionError("not in steady state")
    feeds = machine.wdt().feeds
    accepted = app.rescaler.accepted
    for _ in range(300):  # pulses keep arriving (handled between passes, outside the lock)
        micropython.heap_lock()
        try:
            app.step(time.ticks_us())
        finally:
            micropython.heap_unlock()
        time.sleep_us(1000)
    expect_equal(machine.wdt().feeds - feeds, 300, "every locked pass completed and fed the watchdog")
    expect_equal(app.rescaler.accepted - accepted >= 14, True, "pulses were read during the locked passes")


def case_steady_main_loop_pass_does_not_allocate_pio():
    _steady_passes_do_not_allocate("pio")


def case_steady_main_loop_pass_does_not_allocate_irq():
    _steady_passes_do_not_allocate("irq")
