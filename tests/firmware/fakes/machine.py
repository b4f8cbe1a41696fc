# Fake `machine` for the MicroPython unix port: Pin (levels, hard/soft edge IRQs), PWM (records every
# duty_ns), WDT (expires in virtual time by raising WatchdogReset), disable_irq/enable_irq, and mem32 for
# the watchdog's CTRL register only (clearing ENABLE pauses it, as on the RP2040).
# A hard IRQ handler is called between micropython.heap_lock() and heap_unlock(), as on the board it
# must not allocate: if it does, the MemoryError propagates to the test.
import micropython

import time

_level = {}  # GPIO id -> 0/1
_irq = {}  # GPIO id -> [handler, trigger, hard, pin_object, calls]
_pwm = {}  # GPIO id -> PWM
_wdt = []  # every WDT created (the board allows one)
_irq_disabled = [0]
irq_errors = []


class WatchdogReset(BaseException):
    """The watchdog expired: on the board, a reset. Not an Exception, so main's loop cannot catch it."""


class Pin:
    IN = 0
    OUT = 1
    OPEN_DRAIN = 2
    PULL_UP = 1
    PULL_DOWN = 2
    IRQ_FALLING = 4
    IRQ_RISING = 8

    def __init__(self, id, mode=-1, pull=-1, value=None):
        if not isinstance(id, int) or not 0 <= id <= 29:
            raise ValueError("fake Pin: GPIO %r does not exist on the RP2040" % (id,))
        self._id = id
        self.mode = mode
        self.pull = pull
        if id not in _level:
            _level[id] = 1 if pull == Pin.PULL_UP else 0
        if value is not None:
            _level[id] = 1 if value else 0

    def value(self, v=None):
        if v is None:
            return _level[self._id]
        _level[self._id] = 1 if v else 0
        return None

    def on(self):
        _level[self._id] = 1

    def off(self):
        _level[self._id] = 0

    def irq(self, handler=None, trigger=12, hard=False):
        if handler is None:
            _irq.pop(self._id, None)
        else:
            _irq[self._id] = [handler, trigger, hard, self, 0]

    def id(self):
        return self._id


def drive(gpio, level):
    """The outside world sets an input pin's level; an edge fires its IRQ handler."""
    level = 1 if level else 0
    old = _level.get(gpio, 0)
    _level[gpio] = level
    if old == level:
        return
    entry = _irq.get(gpio)
    if entry is None:
        return
    handler, trigger, hard, pin, _ = entry
    if not trigger & (Pin.IRQ_RISING if level else Pin.IRQ_FALLING):
        return
    if _irq_disabled[0]:
        raise AssertionError("fake machine: edge while IRQs are disabled (a test bug, not firmware)")
    if hard:
        micropython.heap_lock()
        try:
            handler(pin)
        finally:
            micropython.heap_unlock()
    else:
        handler(pin)
    entry[4] += 1


def level(gpio):
    return _level.get(gpio, 0)


def irq_calls(gpio):
    entry = _irq.get(gpio)
    return 0 if entry is None else entry[4]


def disable_irq():
    _irq_disabled[0] += 1
    return 1


def enable_irq(state):
    if _irq_disabled[0] <= 0:
        raise AssertionError("fake machine: enable_irq without disable_irq")
    _irq_disabled[0] -= 1


class PWM:
    def __init__(self, pin, freq=0, duty_ns=None, duty_u16=None, invert=False):
        gpio = pin.id() if isinstance(pin, Pin) else pin
        self._gpio = gpio
        self._freq = 0
        self._duty_ns = 0
        self.history = []  # [abs_us, duty_ns] for every change
        self.created_us = time.now()
        self.stopped_at_us = -1  # deinit: no pulse any more
        _pwm[gpio] = self
        if freq:
            self.freq(freq)
        if duty_ns is not None:
            self.duty_ns(duty_ns)

    def freq(self, f=None):
        if f is None:
            return self._freq
        if not 8 <= f <= 62500000:
            raise ValueError("fake PWM: freq %r out of range" % (f,))
        self._freq = f
        return None

    def duty_ns(self, ns=None):
        if ns is None:
            return self._duty_ns
        if not isinstance(ns, int) or ns < 0:
            raise ValueError("fake PWM: duty_ns must be a non-negative int, got %r" % (ns,))
        if self._freq and ns > 1000000000 // self._freq:
            raise ValueError("fake PWM: duty_ns %d is longer than the period" % ns)
        self._duty_ns = ns
        self.history.append([time.now(), ns])
        return None

    def deinit(self):
        self._freq = 0
        self._duty_ns = 0
        self.history.append([time.now(), 0])
        self.stopped_at_us = time.now()


def pwm(gpio):
    return _pwm.get(gpio)


class WDT:
    def __init__(self, id=0, timeout=5000):
        if _wdt:
            raise AssertionError("fake WDT: the RP2040 has one watchdog, created twice")
        if not 1 <= timeout <= 8388:
            raise ValueError("fake WDT: timeout %r ms is outside the RP2040's 1..8388 ms" % (timeout,))
        self.timeout_us = timeout * 1000
        self.started_us = time.now()
        self.last_feed_us = self.started_us
        self.feeds = 0
        self.max_gap_us = 0
        self.expired_at_us = -1
        self.enabled = True  # the RP2040's CTRL.ENABLE (mem32 below can clear it, as the hardware allows)
        self.disabled_at_us = -1
        _wdt.append(self)
        time.add_device(self)

    def feed(self):
        now = time.now()
        gap = now - self.last_feed_us
        if gap > self.max_gap_us:
            self.max_gap_us = gap
        self.last_feed_us = now
        self.feeds += 1

    def _run_until(self, abs_us):
        deadline = self.last_feed_us + self.timeout_us
        if self.enabled and abs_us > deadline:
            self.expired_at_us = deadline
            time.set_now(deadline)
            raise WatchdogReset("watchdog expired at %d us (last feed %d us)" % (deadline, self.last_feed_us))


def wdt():
    return _wdt[0] if _wdt else None


WATCHDOG_CTRL = 0x40058000  # RP2040 datasheet 4.7.6: CTRL, bit 30 ENABLE (the timer pauses when clear)
_ALIASES = {0x0000: "write", 0x1000: "xor", 0x2000: "set", 0x3000: "clear"}  # datasheet 2.1.2
_CTRL_ENABLE = 1 << 30


class _Mem32:
    """``machine.mem32`` for the one register the firmware touches, the watchdog's CTRL (through any of its
    atomic aliases). Any other address is an AssertionError: the fake does not guess at hardware."""

    def _ctrl(self):
        w = wdt()
        return _CTRL_ENABLE if (w is not None and w.enabled) else 0

    def __getitem__(self, addr):
        if addr == WATCHDOG_CTRL:
            return self._ctrl()
        raise AssertionError("fake mem32: read of unmodelled address %#x" % addr)

    def __setitem__(self, addr, value):
        op = _ALIASES.get(addr - WATCHDOG_CTRL)
        if op is None:
            raise AssertionError("fake mem32: write to unmodelled address %#x" % addr)
        old = self._ctrl()
        new = {"write": value, "xor": old ^ value, "set": old | value, "clear": old & ~value}[op]
        w = wdt()
        if w is not None and w.enabled and not new & _CTRL_ENABLE:
            w.enabled = False
            w.disabled_at_us = time.now()
        elif w is not None and new & _CTRL_ENABLE:
            w.enabled = True


mem32 = _Mem32()


def freq(hz=None):
    return 125000000 if hz is None else None


def reset():
    raise WatchdogReset("machine.reset()")


def unique_id():
    return b"\x00\x01\x02\x03\x04\x05\x06\x07"
