# Pure logic of the top-rotor rescaler: pulse mapping, failsafe and slew limit.
#
# Runs unchanged under MicroPython (on the XIAO RP2040) and CPython (tests/firmware). It imports nothing
# and never reads a clock: time comes in as a ticks_us() value. All arithmetic is on small integers
# (below 2**30, so no long-int allocation on the RP2040), outputs are pulse widths in nanoseconds, ready
# for machine.PWM.duty_ns().

ACQUIRING = 0  # no valid signal since boot
TRACKING = 1  # signal valid: output follows the receiver
LOST = 2  # signal lost: failsafe output, latched until RECOVER_PULSES good pulses

STATE_NAMES = ("ACQUIRING", "TRACKING", "LOST")

TICKS_PERIOD = 1 << 30  # time.ticks_us() wraps here on the RP2040
_TICKS_HALF = TICKS_PERIOD >> 1

_MAX_DT_US = 50000  # a longer gap between updates counts as this much for the slew limit
_AGE_CAP_US = 1 << 28  # "time since the last good pulse" saturates here instead of wrapping


def ticks_diff(a, b):
    """a - b for two ticks_us() values, like time.ticks_diff on the RP2040 (period 2**30). Every
    intermediate stays inside the RP2040's small-int range (|x| < 2**30), so nothing is allocated."""
    d = a - b
    if d >= _TICKS_HALF:
        d = d - _TICKS_HALF - _TICKS_HALF
    elif d < -_TICKS_HALF:
        d = d + _TICKS_HALF + _TICKS_HALF
    return d


def map_pulse_ns(pulse_us, rx_min_us, rx_max_us, servo_min_us, servo_max_us, reverse):
    """The servo pulse (ns) for a receiver pulse (us): linear from the receiver's calibrated range onto
    the servo's, clamped at both end points, optionally reversed, rounded to the nearest ns."""
    if pulse_us < rx_min_us:
        pulse_us = rx_min_us
    elif pulse_us > rx_max_us:
        pulse_us = rx_max_us
    span_rx = rx_max_us - rx_min_us
    d = pulse_us - rx_min_us
    if reverse:
        d = span_rx - d
    scaled = d * (servo_max_us - servo_min_us)  # < 2**30 for any sane calibration (checked in Rescaler)
    q = scaled // span_rx
    r = scaled - q * span_rx
    return (servo_min_us + q) * 1000 + (r * 1000 + (span_rx >> 1)) // span_rx


class Rescaler:
    """Receiver pulse in, servo pulse out, with the failsafe.

    update(now_us, pulse_us) is called once per main-loop pass: now_us is time.ticks_us(), pulse_us the
    newest measured pulse width since the previous call, or -1 when none arrived. It returns the servo
    pulse in ns (0 means "no pulse": nothing has been commanded yet in "hold" mode).

    - A pulse outside [valid_min_us, valid_max_us] is rejected: counted, and it breaks a recovery streak.
    - No good pulse for loss_timeout_us: LOST. The loss is latched: the age of the last good pulse is a
      saturating counter summed from per-pass differences, never a stored timestamp compared later, so a
      ticks_us wrap cannot make an old pulse look fresh. Leaving LOST (or ACQUIRING) takes recover_pulses
      consecutive good pulses, each within loss_timeout_us of the previous one.
    - In LOST the output holds its last target (failsafe_hold) or goes to safe_us.
    - The output moves towards its target at most slew_us_per_s (0: no limit).
    """

    def __init__(
        self,
        now_us,
        rx_min_us=1000,
        rx_max_us=2000,
        servo_min_us=500,
        servo_max_us=2500,
        reverse=False,
        valid_min_us=800,
        valid_max_us=2200,
        recover_pulses=5,
        loss_timeout_us=200000,
        failsafe_hold=True,
        safe_us=1500,
        slew_us_per_s=4000,
    ):
        check_calibration(
            rx_min_us,
            rx_max_us,
            servo_min_us,
            servo_max_us,
            valid_min_us,
            valid_max_us,
            recover_pulses,
            loss_timeout_us,
            safe_us,
            slew_us_per_s,
        )
        self.rx_min_us = rx_min_us
        self.rx_max_us = rx_max_us
        self.servo_min_us = servo_min_us
        self.servo_max_us = servo_max_us
        self.reverse = bool(reverse)
        self.valid_min_us = valid_min_us
        self.valid_max_us = valid_max_us
        self.recover_pulses = recover_pulses
        self.loss_timeout_us = loss_timeout_us
        self.failsafe_hold = bool(failsafe_hold)
        self.safe_ns = safe_us * 1000
        self.slew_us_per_s = slew_us_per_s

        self.state = ACQUIRING
        self.streak = 0  # consecutive good pulses while not TRACKING
        self.age_us = _AGE_CAP_US  # time since the last good pulse, saturating
        self.last_update_us = now_us
        self.target_ns = 0 if self.failsafe_hold else self.safe_ns
        self.out_ns = self.target_ns
        # counters (read by calibrate.py and the tests)
        self.accepted = 0
        self.rejected = 0
        self.losses = 0
        self.recoveries = 0
        self.last_pulse_us = -1
        self.reject_age_us = _AGE_CAP_US  # time since the last rejected pulse, saturating

    def update(self, now_us, pulse_us):
        dt = ticks_diff(now_us, self.last_update_us)
        self.last_update_us = now_us
        if dt < 0:
            # time went backwards: a stall of more than half the ticks period. Nothing is fresh.
            dt = _MAX_DT_US
            self.age_us = _AGE_CAP_US
        gap = self.age_us + dt
        self.age_us = gap if gap < _AGE_CAP_US else _AGE_CAP_US
        gap = self.reject_age_us + dt
        self.reject_age_us = gap if gap < _AGE_CAP_US else _AGE_CAP_US

        if self.state == TRACKING and self.age_us > self.loss_timeout_us:
            self.state = LOST
            self.losses += 1
            self.streak = 0
            if not self.failsafe_hold:
                self.target_ns = self.safe_ns

        if pulse_us >= 0:
            self.last_pulse_us = pulse_us
            if self.valid_min_us <= pulse_us <= self.valid_max_us:
                self._good(pulse_us)
            else:
                self.rejected += 1
                self.reject_age_us = 0
                self.streak = 0

        self._slew(dt)
        return self.out_ns

    def _good(self, pulse_us):
        fresh = self.age_us <= self.loss_timeout_us
        self.age_us = 0
        self.accepted += 1
        if self.state != TRACKING:
            if fresh and self.streak > 0:
                self.streak += 1
            else:
                self.streak = 1  # the first one, or the previous good pulse is too old to chain with
            if self.streak < self.recover_pulses:
                return
            if self.state == LOST:
                self.recoveries += 1
            self.state = TRACKING
            self.streak = 0
        self.target_ns = map_pulse_ns(
            pulse_us, self.rx_min_us, self.rx_max_us, self.servo_min_us, self.servo_max_us, self.reverse
        )

    def _slew(self, dt):
        target = self.target_ns
        out = self.out_ns
        if out == target:
            return
        if out == 0 or target == 0 or self.slew_us_per_s == 0:
            self.out_ns = target  # first command (no known position to slew from), or no limit
            return
        if dt > _MAX_DT_US:
            dt = _MAX_DT_US
        step = self.slew_us_per_s * dt // 1000  # us/s * us = 1e-6 us = 1e-3 ns
        if target > out:
            out += step
            self.out_ns = target if out > target else out
        else:
            out -= step
            self.out_ns = target if out < target else out

    def rejecting(self, window_us):
        """True when a pulse was rejected within the last window_us."""
        return self.reject_age_us <= window_us


def check_calibration(
    rx_min_us,
    rx_max_us,
    servo_min_us,
    servo_max_us,
    valid_min_us,
    valid_max_us,
    recover_pulses,
    loss_timeout_us,
    safe_us,
    slew_us_per_s,
):
    """Raise ValueError naming the first implausible setting (config.py)."""
    if not 500 <= rx_min_us < rx_max_us <= 2600:
        raise ValueError("config: need 500 <= RX_MIN_US < RX_MAX_US <= 2600, got %d, %d" % (rx_min_us, rx_max_us))
    if not 300 <= servo_min_us < servo_max_us <= 2800:
        raise ValueError(
            "config: need 300 <= SERVO_MIN_US < SERVO_MAX_US <= 2800, got %d, %d" % (servo_min_us, servo_max_us)
        )
    if not 0 < valid_min_us <= rx_min_us or not rx_max_us <= valid_max_us <= 3000:
        raise ValueError(
            "config: need 0 < VALID_MIN_US <= RX_MIN_US and RX_MAX_US <= VALID_MAX_US <= 3000, got %d, %d"
            % (valid_min_us, valid_max_us)
        )
    if not 1 <= recover_pulses <= 1000:
        raise ValueError("config: RECOVER_PULSES must be 1..1000, got %d" % recover_pulses)
    if not 20000 <= loss_timeout_us <= 10000000:
        raise ValueError("config: LOSS_TIMEOUT_MS must be 20..10000, got %d us" % loss_timeout_us)
    if not servo_min_us <= safe_us <= servo_max_us:
        raise ValueError("config: SAFE_US %d is outside SERVO_MIN_US..SERVO_MAX_US" % safe_us)
    if not 0 <= slew_us_per_s <= 20000:
        raise ValueError("config: SLEW_US_PER_S must be 0..20000, got %d" % slew_us_per_s)


def from_config(cfg, now_us):
    """A Rescaler built from the config module (or any object with its names)."""
    if cfg.FAILSAFE not in ("hold", "safe"):
        raise ValueError("config: FAILSAFE must be 'hold' or 'safe', got %r" % (cfg.FAILSAFE,))
    return Rescaler(
        now_us,
        rx_min_us=cfg.RX_MIN_US,
        rx_max_us=cfg.RX_MAX_US,
        servo_min_us=cfg.SERVO_MIN_US,
        servo_max_us=cfg.SERVO_MAX_US,
        reverse=cfg.REVERSE,
        valid_min_us=cfg.VALID_MIN_US,
        valid_max_us=cfg.VALID_MAX_US,
        recover_pulses=cfg.RECOVER_PULSES,
        loss_timeout_us=cfg.LOSS_TIMEOUT_MS * 1000,
        failsafe_hold=cfg.FAILSAFE == "hold",
        safe_us=cfg.SAFE_US,
        slew_us_per_s=cfg.SLEW_US_PER_S,
    )
