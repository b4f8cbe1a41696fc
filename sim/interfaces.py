"""The contract between the plant and everything that drives or observes it.

``PlantInputs`` is what the hardware's actuators receive (already through PX4's output mapping and
the RP2040 rescaler); ``PlantTruth`` is the ground truth the sensors (Vicon emulator, the emulated
boards' IMU/EKF stand-ins and RAW_RPM) observe. World frame: NED with north = the room's x axis,
east = -(room y), down = -(room z). Body frame: FRD. Yaw, rotor angle and rotor speed are positive
in the rotor's spin direction, which is +z of FRD (clockwise seen from above).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from spero_onboard.core.frozen import fast_init


@fast_init
@dataclass(frozen=True, slots=True)
class PlantInputs:
    # FC1 outputs (PX4 "Peripheral via Actuator Set 1..6"), in the [-1, 1] actuator space, already
    # zeroed / held as PX4 does when disarmed (the emulated FC1 applies those rules, not the plant).
    rotor_esc: float = 0.0  # set 1: -1 full brake/reverse torque, 0 neutral, +1 full drive
    cb_throttle_left: float = -1.0  # set 2: -1 stopped .. +1 max thrust
    cb_throttle_right: float = -1.0  # set 3
    cb_tilt_left: float = 0.0  # set 4: servo command; the plant maps -1..+1 to -90..+90 deg
    cb_tilt_right: float = 0.0  # set 5
    cop_rail: float = -1.0  # set 6: -1 forward end, +1 aft end
    # Top-rotor servo (RP2040 output), as the flip angle the servo is commanded to, deg (0 = opposite).
    wing_flip_target_deg: float = 0.0
    # FC2's four quad motors, normalised thrust command 0..1 each (front-right, rear-left, front-left, rear-right:
    # PX4's quad-x order).
    quad_throttle: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    # FC2's fixed-wing pitch command (an elevator), -1..+1, + = nose up. The plant applies it only in forward
    # flight (wing same/latched, rotor stopped) as a pitch moment proportional to dynamic pressure.
    fw_elevator: float = 0.0


# built once per tick by the (compiled) plant and by the quad plant: 21 fields, ~3 us with the dataclass's own
# per-field object.__setattr__ (tests/unit/test_frozen.py checks it against that __init__)
@fast_init
@dataclass(frozen=True, slots=True)
class PlantTruth:
    t_s: float
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    q_frd_to_ned_wxyz: tuple[float, float, float, float]
    rates_frd_rad_s: tuple[float, float, float]
    rotor_angle_rad: float  # rotor relative to the body, 0 = the lock angle (wing spans the body's y axis)
    rotor_speed_rad_s: float  # relative to the body
    rotor_accel_rad_s2: float
    cb_speed_left_rad_s: float  # counterbalance motor speeds, for RAW_RPM
    cb_speed_right_rad_s: float
    cb_thrust_left_n: float
    cb_thrust_right_n: float
    cb_tilt_left_deg: float  # actual servo angle
    cb_tilt_right_deg: float
    cop_rail_m: float  # actual carriage position, 0 = forward end
    wing_flip_deg: float  # actual flip angle, 0 = opposite, 190 = same
    wing_latched: bool
    quad_thrust_n: tuple[float, float, float, float]
    landed: bool
    airspeed_m_s: float
    extras: dict[str, float] = field(default_factory=dict)  # diagnostics (lift split, drag, ...)
