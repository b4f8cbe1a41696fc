# Receiver pulse measurement with a hard edge interrupt: the fallback when no PIO state machine is free.
#
# The handler runs in hard-IRQ context, so it must not allocate: it uses only a preallocated int array,
# small-int arithmetic and a bound method created once in __init__ (reading self._edge anew would
# allocate a bound-method object on every edge).
import array
import time

import machine
from machine import Pin

_RISE = 0  # ticks_us of the last rising edge
_ARMED = 1  # 1 after a rising edge, until the falling edge that ends the pulse
_WIDTH = 2  # width of the last complete pulse, us
_SEQ = 3  # count of complete pulses (wraps at 2**24)


class IrqPulseReader:
    """read() -> the width (us) of the newest complete high pulse since the previous read, or -1."""

    def __init__(self, pin_id):
        self._pin = Pin(pin_id, Pin.IN, Pin.PULL_DOWN)  # a cut wire reads low: no pulses, not a stuck high
        self._buf = array.array("i", (0, 0, 0, 0))
        self._seen = 0
        self._handler = self._edge  # the bound method, allocated once here and never in the handler
        self._pin.irq(handler=self._handler, trigger=Pin.IRQ_RISING | Pin.IRQ_FALLING, hard=True)

    def _edge(self, pin):
        t = time.ticks_us()
        b = self._buf
        if pin.value():
            b[_RISE] = t
            b[_ARMED] = 1
        elif b[_ARMED]:
            b[_ARMED] = 0
            b[_WIDTH] = time.ticks_diff(t, b[_RISE])
            b[_SEQ] = (b[_SEQ] + 1) & 0xFFFFFF  # stays a small int on the RP2040

    def read(self):
        state = machine.disable_irq()  # width and sequence number are read as one consistent pair
        seq = self._buf[_SEQ]
        width = self._buf[_WIDTH]
        machine.enable_irq(state)
        if seq == self._seen:
            return -1
        self._seen = seq
        return width

    def close(self):
        self._pin.irq(handler=None)
