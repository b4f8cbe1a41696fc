"""The software-in-the-loop plant: SPERO's physics, a Vicon emulator, two emulated PX4 boards, a scripted pilot."""
