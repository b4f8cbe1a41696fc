# Pins and calibration of the top-rotor servo rescaler (Seeed XIAO RP2040).
# This is the one file to edit on the bench: copy it back with
#   mpremote cp firmware_rp2040/config.py :config.py
# and reset the board. Every time below is in microseconds (_US) or milliseconds (_MS).
#
# XIAO RP2040 header -> RP2040 GPIO:
#   D0 GP26  D1 GP27  D2 GP28  D3 GP29  D4 GP6  D5 GP7  D6 GP0  D7 GP1  D8 GP2  D9 GP4  D10 GP3
# No RP2040 pin is 5 V tolerant: the receiver's signal must be 3.3 V (see README, "Signal level").

# --- pins (GPIO numbers, not D numbers)
RX_PIN = 1  # D7: receiver channel signal in
SERVO_PIN = 4  # D9: wing-flip servo signal out
LED_RED_PIN = 17  # XIAO user RGB LED, active low
LED_GREEN_PIN = 16
LED_BLUE_PIN = 25
LED_ACTIVE_LOW = True

# --- pulse measurement: "pio" (an rp2 PIO state machine) or "irq" (hard edge interrupt, the fallback)
PULSE_BACKEND = "pio"
PIO_SM_ID = 0  # state machine 0..7

# --- receiver calibration: the pulse the receiver sends at the two ends of the stick/switch travel
RX_MIN_US = 1000
RX_MAX_US = 2000

# --- servo calibration: the pulses that put the wing at its two end positions (190 deg apart)
SERVO_MIN_US = 500
SERVO_MAX_US = 2500
REVERSE = False  # True: RX_MIN_US maps to SERVO_MAX_US
SERVO_FREQ_HZ = 50

# --- failsafe
VALID_MIN_US = 800  # a pulse outside [VALID_MIN_US, VALID_MAX_US] is rejected (noise, glitch)
VALID_MAX_US = 2200
RECOVER_PULSES = 5  # consecutive good pulses needed to (re)acquire the signal
LOSS_TIMEOUT_MS = 200  # no good pulse for this long: signal lost (latched until RECOVER_PULSES)
FAILSAFE = "hold"  # on loss: "hold" the last position, or go to "safe" = SAFE_US
SAFE_US = 1500
SLEW_US_PER_S = 4000  # output slew limit (pulse microseconds per second); 0 disables it

# --- main loop and watchdog
LOOP_PERIOD_US = 1000
DEV = False  # True: never start the watchdog (mpremote can interrupt at any time)
DEV_WINDOW_MS = 3000  # after boot: press BOOT in this window to stay in development mode (no watchdog)
WDT_TIMEOUT_MS = 1000  # the RP2040 allows at most 8388 ms
