# Receiver pulse measurement with an rp2 PIO state machine: counts the high time of every pulse in
# hardware and pushes it to the RX FIFO, so the CPU never waits on an edge.
#
# The loop "high" takes 2 PIO cycles; at PIO_FREQ_HZ = 2 MHz one count is 1 us of high time. A pulse
# that starts before the state machine does is skipped (the program first waits for the pin to be low).
# A line stuck high never pushes (the count keeps running), a line stuck low never pushes either: both
# end as a lost signal in rescale.Rescaler.
import rp2
from machine import Pin

PIO_FREQ_HZ = 2000000  # 2 cycles per count -> 1 count per microsecond


@rp2.asm_pio(fifo_join=rp2.PIO.JOIN_RX)
def high_time():
    wrap_target()  # the names in this body are the PIO assembler's, provided by rp2.asm_pio
    wait(0, pin, 0)
    wait(1, pin, 0)  # rising edge
    mov(x, invert(null))  # x = 0xFFFFFFFF
    label("high")
    jmp(x_dec, "next")  # one count per pass
    label("next")
    jmp(pin, "high")  # still high: count again
    mov(isr, invert(x))  # ~x = passes counted
    push(noblock)  # a full FIFO drops the newest; read() keeps only the newest anyway
    wrap()


class PioPulseReader:
    """read() -> the width (us) of the newest pulse the state machine measured since the previous read,
    or -1. Drains the FIFO, so stale widths never queue up behind a slow main loop."""

    def __init__(self, pin_id, sm_id=0):
        self._pin = Pin(pin_id, Pin.IN, Pin.PULL_DOWN)
        self._sm = rp2.StateMachine(sm_id, high_time, freq=PIO_FREQ_HZ, in_base=self._pin, jmp_pin=self._pin)
        self._sm.active(1)

    def read(self):
        sm = self._sm
        width = -1
        n = sm.rx_fifo()
        while n:
            width = sm.get()
            n -= 1
        return width

    def close(self):
        self._sm.active(0)
