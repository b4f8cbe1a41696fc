# Status on the XIAO RP2040's user RGB LED (GP17 red, GP16 green, GP25 blue; active low).
#
#   green steady          signal tracked, output follows the receiver
#   green + red (yellow)  tracked, but a pulse was rejected within the last second (noisy signal)
#   red blinking 2 Hz     no valid signal: failsafe (LOST), or not yet acquired since boot (ACQUIRING)
#   blue blinking 2 Hz    first seconds after boot: press BOOT now to stay in development mode
#   blue steady           development mode: the watchdog is off
from machine import Pin

import rescale


class StatusLeds:
    def __init__(self, red_pin, green_pin, blue_pin, active_low=True):
        self._off = 1 if active_low else 0
        self._r = Pin(red_pin, Pin.OUT, value=self._off)
        self._g = Pin(green_pin, Pin.OUT, value=self._off)
        self._b = Pin(blue_pin, Pin.OUT, value=self._off)
        self._shown = -1

    def set(self, red, green, blue):
        code = (1 if red else 0) | (2 if green else 0) | (4 if blue else 0)
        if code == self._shown:
            return
        self._shown = code
        on = 1 - self._off
        self._r.value(on if red else self._off)
        self._g.value(on if green else self._off)
        self._b.value(on if blue else self._off)

    def show(self, state, rejecting, dev_window, dev, now_ms):
        blink = (now_ms // 250) & 1
        if state == rescale.TRACKING:
            self.set(rejecting, True, dev or (dev_window and blink))
        else:
            self.set(blink, False, dev or (dev_window and blink))
