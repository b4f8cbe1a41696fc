# Test-side receiver: drives a fake GPIO with servo pulses in virtual time (one pulse per frame).
import machine
import time


class PulseTrain:
    """Every period_us, a high pulse of `width_us` us on `gpio` (None: no pulse in that frame).
    `queue` (a list) overrides width_us for the next frames, one entry per frame."""

    def __init__(self, gpio, width_us=None, period_us=20000, first_at_us=None):
        self.gpio = gpio
        self.width_us = width_us
        self.period_us = period_us
        self.queue = []
        self.sent = 0
        self._next = time.now() + 1000 if first_at_us is None else first_at_us
        time.schedule(self._next, self._frame)

    def _frame(self):
        w = self.queue.pop(0) if self.queue else self.width_us
        if w is not None and w > 0:
            machine.drive(self.gpio, 1)
            time.schedule(time.now() + w, self._fall)
        self._next += self.period_us
        time.schedule(self._next, self._frame)

    def _fall(self):
        machine.drive(self.gpio, 0)
        self.sent += 1
