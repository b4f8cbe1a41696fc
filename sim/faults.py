"""Fault injection by name (SPEC section 6, issue 3). Each fault names where it acts.

``FAULTS[name]`` says which part of the world the fault belongs to; the runner (sim/world.py) applies
it at its time and, for faults with a duration, clears it after. To add a fault: add a row here and
handle its ``target`` in ``World._apply_fault`` (plant faults only need the plant's ``set_fault``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Target = Literal["plant", "vicon", "fc1", "fc2", "daemon"]


@dataclass(frozen=True, slots=True)
class FaultInfo:
    target: Target
    description: str


FAULTS: dict[str, FaultInfo] = {
    "rotor-fails-to-stop": FaultInfo("plant", "the main rotor ESC's braking has no effect; the rotor only coasts"),
    "latch-fails": FaultInfo("plant", "the wing's passive latch never engages"),
    "flip-not-done": FaultInfo("plant", "the wing-flip servo ignores its command"),
    "cb-esc-dead": FaultInfo("plant", "the right counterbalance ESC gives no thrust"),
    "cb-tilt-stuck": FaultInfo("plant", "both counterbalance tilt servos freeze where they are"),
    "cop-rail-stall": FaultInfo("plant", "the centre-of-pressure rail freezes"),
    "gust": FaultInfo("plant", "a headwind gust profile"),
    "yaw-load": FaultInfo("plant", "a step of external yaw moment against the counterbalances (the paper's Fig. 4d)"),
    "mocap-dropout": FaultInfo("vicon", "the vehicle is occluded: Vicon sends all-zero poses"),
    "mocap-jump": FaultInfo("vicon", "the mocap pose jumps by 0.5 m (a re-definition of the body)"),
    "fc1-link-loss": FaultInfo("fc1", "FC1's link drops every frame both ways"),
    "fc2-link-loss": FaultInfo("fc2", "FC2's link drops every frame both ways"),
    "fc1-reboot": FaultInfo("fc1", "FC1 reboots: heartbeat gap, fresh boot time, origin lost"),
    "fc2-reboot": FaultInfo("fc2", "FC2 reboots: heartbeat gap, fresh boot time, origin lost"),
    "daemon-crash": FaultInfo("daemon", "the daemon is killed (SIGKILL) and restarted, as systemd would"),
    "daemon-hang": FaultInfo("daemon", "the daemon's process stops (SIGSTOP); the watchdog restarts it"),
}
