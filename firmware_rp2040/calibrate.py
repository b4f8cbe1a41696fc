# Bench helpers for calibration (README, "Calibration"). Use them at the board's REPL (mpremote repl,
# Ctrl-C to stop main.py), so a servo pulse you set stays on while you measure:
#   >>> import calibrate; calibrate.receiver(15)    # receiver end points, printed once a second
#   >>> calibrate.servo(1500)                       # hold the servo at a pulse width (us)
import time

import machine

import config


def receiver(seconds=10, cfg=None):
    """Print the receiver's pulse widths once a second: count, min, max and the newest, in us."""
    if cfg is None:
        cfg = config
    import main

    reader = main.make_reader(cfg)
    end = time.ticks_add(time.ticks_ms(), seconds * 1000)
    lo, hi, last, n = 1 << 20, -1, -1, 0
    next_print = time.ticks_add(time.ticks_ms(), 1000)
    result = []
    while time.ticks_diff(end, time.ticks_ms()) >= 0:
        w = reader.read()
        if w >= 0:
            n += 1
            last = w
            lo = w if w < lo else lo
            hi = w if w > hi else hi
        if time.ticks_diff(time.ticks_ms(), next_print) >= 0:
            next_print = time.ticks_add(next_print, 1000)
            print("pulses %d  min %d us  max %d us  last %d us" % (n, lo if n else -1, hi, last))
            result.append((n, lo if n else -1, hi, last))
            lo, hi, n = 1 << 20, -1, 0
        time.sleep_ms(1)
    reader.close()
    return result


def servo(pulse_us, cfg=None):
    """Drive the servo with a fixed pulse (us) until the next reset; returns the PWM."""
    if cfg is None:
        cfg = config
    if not 300 <= pulse_us <= 2800:
        raise ValueError("servo pulse %d us is outside 300..2800" % pulse_us)
    pwm = machine.PWM(machine.Pin(cfg.SERVO_PIN), freq=cfg.SERVO_FREQ_HZ, duty_ns=pulse_us * 1000)
    print("servo on GP%d: %d us" % (cfg.SERVO_PIN, pulse_us))
    return pwm
