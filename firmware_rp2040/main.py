# Top-rotor servo rescaler, main loop (runs at boot on the XIAO RP2040).
#
# Each pass: read the newest receiver pulse (PIO or IRQ), run it through rescale.Rescaler (mapping,
# failsafe, slew limit), write the servo pulse with PWM.duty_ns when it changed, update the LEDs, then
# feed the watchdog. The feed is the last thing a pass does and depends on nothing but the pass
# completing: a lost receiver signal is an ordinary failsafe pass and keeps feeding, while a loop that
# hangs or fails on every pass stops feeding and the watchdog resets the board.
#
# The watchdog runs from boot on every path that drives the servo: it is started once the configuration
# is known good and before the servo's PWM exists, so a hang in the very first pass is reset too.
# Development mode never drives the servo: DEV = True in config.py (neither servo nor watchdog is
# started), or BOOT pressed within DEV_WINDOW_MS of boot (the servo's PWM is stopped first, then the
# watchdog, and main.py returns to the REPL for mpremote).
import sys
import time

import machine
import micropython
import rp2

import config
import leds
import rescale

_BOOTSEL_POLL_US = 50000
# MicroPython's machine.WDT cannot be stopped, but the RP2040's watchdog can: clearing CTRL.ENABLE pauses
# it (RP2040 datasheet 4.7.6, WATCHDOG CTRL bit 30; the Pico SDK's watchdog_disable() does exactly this),
# through the register block's atomic-clear alias at +0x3000 (datasheet 2.1.2).
_WATCHDOG_CTRL = 0x40058000
_ATOMIC_CLEAR = 0x3000
_CTRL_ENABLE = 1 << 30
_WDT_MAX_MS = 8388  # the RP2040's longest watchdog timeout


def watchdog_off():
    """Stop the running watchdog (development mode only: the servo is no longer driven)."""
    machine.mem32[_WATCHDOG_CTRL + _ATOMIC_CLEAR] = _CTRL_ENABLE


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
        self.leds = leds.StatusLeds(cfg.LED_RED_PIN, cfg.LED_GREEN_PIN, cfg.LED_BLUE_PIN, cfg.LED_ACTIVE_LOW)
        if not 1 <= cfg.WDT_TIMEOUT_MS <= _WDT_MAX_MS:
            raise ValueError("config: WDT_TIMEOUT_MS must be 1..%d, got %r" % (_WDT_MAX_MS, cfg.WDT_TIMEOUT_MS))
        if not 40 <= cfg.SERVO_FREQ_HZ <= 400:
            raise ValueError("config: SERVO_FREQ_HZ must be 40..400 (servos: 50), got %r" % (cfg.SERVO_FREQ_HZ,))
        servo_pin = machine.Pin(cfg.SERVO_PIN)  # a bad pin number fails here, before anything is driven
        self.boot_us = now_us
        self.dev = False
        self.dev_window = True  # until DEV_WINDOW_MS after boot, BOOT switches to development mode
        self.bootsel_age_us = _BOOTSEL_POLL_US
        self.last_us = now_us
        self.passes = 0
        self.errors = 0
        # everything above checked the configuration: from here the servo is driven, so watched first
        self.wdt = machine.WDT(timeout=cfg.WDT_TIMEOUT_MS)
        self.out_ns = self.rescaler.out_ns
        try:
            self.pwm = machine.PWM(servo_pin, freq=cfg.SERVO_FREQ_HZ, duty_ns=self.out_ns)
        except Exception:
            watchdog_off()  # nothing drives the servo: the config error path must not reset in a loop
            raise

    def step(self, now_us):
        if self.dev:
            return  # development mode: the servo is not driven any more
        out = self.rescaler.update(now_us, self.reader.read())
        if out != self.out_ns:
            self.pwm.duty_ns(out)
            self.out_ns = out
        if self.dev_window:
            self._dev_window(now_us)
            if self.dev:
                return
        self.leds.show(
            self.rescaler.state, self.rescaler.rejecting(1000000), self.dev_window, self.dev, now_us // 1000
        )
        self.passes = (self.passes + 1) & 0xFFFFFFF  # stays a small int
        self.wdt.feed()

    def _dev_window(self, now_us):
        self.bootsel_age_us += rescale.ticks_diff(now_us, self.last_us)
        self.last_us = now_us
        if self.bootsel_age_us >= _BOOTSEL_POLL_US:
            # rp2.bootsel_button() briefly stops interrupts and flash access: poll it rarely, only here
            self.bootsel_age_us = 0
            if hasattr(rp2, "bootsel_button") and rp2.bootsel_button():
                self.enter_dev_mode()
                return
        if time.ticks_diff(now_us, self.boot_us) >= self.cfg.DEV_WINDOW_MS * 1000:
            self.dev_window = False

    def enter_dev_mode(self):
        """BOOT in the window: stop driving the servo, then stop the watchdog (never the other way round)."""
        self.pwm.deinit()
        self.dev = True
        self.dev_window = False
        watchdog_off()
        self.leds.show(self.rescaler.state, False, False, True, 0)
        print("spero rescaler: development mode (BOOT): servo stopped, watchdog off; main.py returns")


def loop(app, passes=-1):
    """Run app's main loop: passes < 0 forever (the board), else that many passes (tests); it ends when
    BOOT switched to development mode."""
    period_us = app.cfg.LOOP_PERIOD_US
    while passes != 0 and not app.dev:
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


def dev_mode(cfg):
    """DEV = True: nothing drives the servo and no watchdog runs, so mpremote can work at any time
    (calibrate.py's helpers drive the servo by hand at the REPL). Blue steady."""
    print("spero rescaler: DEV = True in config.py: servo not driven, watchdog off (set DEV = False to fly)")
    leds.StatusLeds(cfg.LED_RED_PIN, cfg.LED_GREEN_PIN, cfg.LED_BLUE_PIN, cfg.LED_ACTIVE_LOW).set(False, False, True)


def run(cfg=None, passes=-1):
    """Build the App from config (or cfg) and run its loop. Returns the App (when passes >= 0 or after BOOT
    switched to development mode), or None in development mode (DEV) or when the configuration is unusable."""
    if cfg is None:
        cfg = config
    if hasattr(micropython, "alloc_emergency_exception_buf"):
        micropython.alloc_emergency_exception_buf(128)  # so a hard-IRQ error can still be reported
    if getattr(cfg, "DEV", False):
        dev_mode(cfg)
        return None
    try:
        app = App(cfg, time.ticks_us())
    except (ValueError, AttributeError) as e:
        config_error(cfg, e, passes)
        return None
    return loop(app, passes)


if __name__ == "__main__":
    run()
