# Top-rotor servo rescaler, main loop (runs at boot on the XIAO RP2040).
#
# Each pass: read the newest receiver pulse (PIO or IRQ), run it through rescale.Rescaler (mapping,
# failsafe, slew limit), write the servo pulse with PWM.duty_ns when it changed, update the LEDs, then
# feed the watchdog. The feed is the last thing a pass does and depends on nothing but the pass
# completing: a lost receiver signal is an ordinary failsafe pass and keeps feeding, while a loop that
# hangs or fails on every pass stops feeding and the watchdog resets the board.
import sys
import time

import machine
import micropython
import rp2

import config
import leds
import rescale

_BOOTSEL_POLL_US = 50000


def make_reader(cfg):
    if cfg.PULSE_BACKEND == "pio":
        import pulse_pio

        return pulse_pio.PioPulseReader(cfg.RX_PIN, cfg.PIO_SM_ID)
    if cfg.PULSE_BACKEND == "irq":
        import pulse_irq

        return pulse_irq.IrqPulseReader(cfg.RX_PIN)
    raise ValueError("config: PULSE_BACKEND must be 'pio' or 'irq', got %r" % (cfg.PULSE_BACKEND,))


class App:
    def __init__(self, cfg, now_us):
        self.cfg = cfg
        self.rescaler = rescale.from_config(cfg, now_us)
        self.reader = make_reader(cfg)
        self.out_ns = self.rescaler.out_ns
        self.pwm = machine.PWM(machine.Pin(cfg.SERVO_PIN), freq=cfg.SERVO_FREQ_HZ, duty_ns=self.out_ns)
        self.leds = leds.StatusLeds(cfg.LED_RED_PIN, cfg.LED_GREEN_PIN, cfg.LED_BLUE_PIN, cfg.LED_ACTIVE_LOW)
        self.boot_us = now_us
        self.dev = bool(cfg.DEV)
        self.dev_window = not self.dev  # until DEV_WINDOW_MS after boot, BOOT keeps the watchdog off
        self.bootsel_age_us = _BOOTSEL_POLL_US
        self.last_us = now_us
        self.wdt = None
        self.passes = 0
        self.errors = 0

    def step(self, now_us):
        out = self.rescaler.update(now_us, self.reader.read())
        if out != self.out_ns:
            self.pwm.duty_ns(out)
            self.out_ns = out
        if self.dev_window:
            self._dev_window(now_us)
        self.leds.show(
            self.rescaler.state, self.rescaler.rejecting(1000000), self.dev_window, self.dev, now_us // 1000
        )
        self.passes = (self.passes + 1) & 0xFFFFFFF  # stays a small int
        if self.wdt is not None:
            self.wdt.feed()

    def _dev_window(self, now_us):
        self.bootsel_age_us += rescale.ticks_diff(now_us, self.last_us)
        self.last_us = now_us
        if self.bootsel_age_us >= _BOOTSEL_POLL_US:
            # rp2.bootsel_button() briefly stops interrupts and flash access: poll it rarely, only here
            self.bootsel_age_us = 0
            if hasattr(rp2, "bootsel_button") and rp2.bootsel_button():
                self.dev = True
                self.dev_window = False
                return
        if time.ticks_diff(now_us, self.boot_us) >= self.cfg.DEV_WINDOW_MS * 1000:
            self.dev_window = False
            self.wdt = machine.WDT(timeout=self.cfg.WDT_TIMEOUT_MS)


def loop(app, passes=-1):
    """Run app's main loop: passes < 0 forever (the board), else that many passes (tests)."""
    period_us = app.cfg.LOOP_PERIOD_US
    while passes != 0:
        try:
            app.step(time.ticks_us())
        except Exception as e:  # a pass that fails does not feed the watchdog; persistent failure resets
            app.errors += 1
            if app.errors == 1:
                sys.print_exception(e)
        time.sleep_us(period_us)
        if passes > 0:
            passes -= 1
    return app


def config_error(cfg, error, passes=-1):
    """A config.py the rescaler cannot use: print why, and blink red + blue fast. The servo is not
    driven and the watchdog is not started, so mpremote can fix the file."""
    print("spero rescaler: cannot start:", error)
    status = leds.StatusLeds(cfg.LED_RED_PIN, cfg.LED_GREEN_PIN, cfg.LED_BLUE_PIN, cfg.LED_ACTIVE_LOW)
    while passes != 0:
        blink = (time.ticks_ms() // 100) & 1
        status.set(blink, False, blink)
        time.sleep_ms(10)
        if passes > 0:
            passes -= 1


def run(cfg=None, passes=-1):
    """Build the App from config (or cfg) and run its loop. Returns the App (when passes >= 0), or None
    when the configuration is unusable."""
    if cfg is None:
        cfg = config
    if hasattr(micropython, "alloc_emergency_exception_buf"):
        micropython.alloc_emergency_exception_buf(128)  # so a hard-IRQ error can still be reported
    try:
        app = App(cfg, time.ticks_us())
    except (ValueError, AttributeError) as e:
        config_error(cfg, e, passes)
        return None
    return loop(app, passes)


if __name__ == "__main__":
    run()
