"""The software-in-the-loop plant: SPERO's physics, a Vicon emulator, two emulated PX4 boards, a scripted pilot."""

from sim import native as _native

_native.activate("sim", __path__)  # the compiled plant, Vicon emulator and boards' maths when built (sim/native.py)
