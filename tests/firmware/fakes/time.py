# Fake `time` for the MicroPython unix port: virtual time with the RP2040's ticks (period 2**30), an
# event queue for signal edges, and devices (PIO state machines, the watchdog) that run up to each
# instant. Nothing sleeps: sleep_us/sleep_ms advance the virtual clock and fire what falls due.
TICKS_PERIOD = 1 << 30
_MASK = TICKS_PERIOD - 1
_HALF = TICKS_PERIOD >> 1

_now = 0  # absolute virtual time, us (unbounded; ticks are its low 30 bits)
_events = []  # sorted [at_us, seq, fn]
_seq = 0
_devices = []  # objects with _run_until(abs_us); may raise (the watchdog's reset)


def ticks_us():
    return _now & _MASK


def ticks_ms():
    return (_now // 1000) & _MASK


def ticks_cpu():
    return _now & _MASK


def ticks_diff(a, b):
    return ((a - b + _HALF) & _MASK) - _HALF


def ticks_add(t, delta):
    return (t + delta) & _MASK


def time_ns():
    return _now * 1000


def time():
    return _now // 1000000


def sleep_us(us):
    advance(us)


def sleep_ms(ms):
    advance(ms * 1000)


def sleep(s):
    advance(int(s * 1000000))


# --- test controls (not in the real module)
def now():
    """Absolute virtual time, us."""
    return _now


def set_now(abs_us):
    """Start the clock at abs_us (before anything is scheduled), e.g. just before a ticks wrap."""
    global _now
    _now = abs_us


def schedule(at_us, fn):
    """Call fn() when the virtual clock reaches absolute time at_us."""
    global _seq
    _seq += 1
    item = [at_us, _seq, fn]
    i = len(_events)
    while i > 0 and (_events[i - 1][0], _events[i - 1][1]) > (at_us, _seq):
        i -= 1
    _events.insert(i, item)


def add_device(dev):
    _devices.append(dev)


def _run_devices(until):
    for d in _devices:
        d._run_until(until)


def advance(us):
    global _now
    if us < 0:
        raise ValueError("fake time: cannot advance by a negative %d us" % us)
    end = _now + us
    while _events and _events[0][0] <= end:
        at, _, fn = _events.pop(0)
        if at > _now:
            _run_devices(at)
            _now = at
        fn()
    _run_devices(end)
    _now = end
