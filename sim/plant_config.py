"""Settings of the SIL plant that are not vehicle parameters: the room, ground contact, the model's
own assumptions (wing incidence, aerodynamic damping, latch geometry), the gust profile and the emulated
boards' IMU (``ImuConfig``).

Vehicle parameters (masses, inertias, aerodynamic coefficients, actuator limits) live in
``spero_onboard.core.params.VehicleParams`` and are never repeated here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from spero_onboard.core.params import GRAVITY_M_S2

PLANT_FAULTS: tuple[str, ...] = (
    "rotor-fails-to-stop",
    "latch-fails",
    "flip-not-done",
    "cb-esc-dead",
    "cb-tilt-stuck",
    "cop-rail-stall",
    "gust",
)
"""Fault names ``Plant.set_fault`` accepts (the plant-level subset of the sim's fault list)."""


@dataclass(frozen=True, slots=True)
class PlantConfig:
    # --- room -----------------------------------------------------------------------------------
    table_height_m: float = 0.75  # table top above the floor; NED origin is on the floor under its centre
    table_radius_m: float = 1.0  # the table's footprint: support at table height within this radius
    cg_height_m: float = 0.10  # CG above the landing gear's contact point (assumption)
    # --- ground contact: stiff damped spring, regularised Coulomb friction -----------------------
    contact_stiffness_n_m: float = 3.0e4  # sqrt(k/m) ~ 105 rad/s: 0.21 rad per 2 ms step, RK4-stable
    contact_damping_n_s_m: float = 600.0  # about critical
    friction_mu: float = 0.8
    friction_viscous_n_s_m: float = 300.0  # slope of the regularised friction below sliding
    ground_tilt_stiffness_n_m_rad: float = 30.0  # gear holding roll/pitch level while resting
    ground_tilt_damping_n_m_s_rad: float = 1.8
    gear_radius_m: float = 0.2  # lever of the yaw friction and the gear's tilt-moment limit
    ground_yaw_damping_n_m_s_rad: float = 5.0  # regularised yaw friction slope
    # --- counterbalance motor speed for RAW_RPM: omega = k * sqrt(thrust) ------------------------
    cb_speed_at_max_thrust_rad_s: float = 1500.0
    # --- wing flip and latch --------------------------------------------------------------------
    flip_min_deg: float = 0.0  # mechanical range of the flip
    flip_max_deg: float = 192.0
    latch_engage_deg: float = 190.0
    latch_engage_tol_deg: float = 2.0
    latch_release_deg: float = 185.0
    latch_fails_stop_deg: float = 175.0  # with "latch-fails" the flip settles here (bumper misses the pin)
    # --- forward flight -------------------------------------------------------------------------
    # Fixed-wing model active when the wing is same/latched and the rotor is stopped near the lock angle.
    ff_max_rotor_speed_rad_s: float = 2.0
    ff_max_rotor_angle_rad: float = 0.15
    # Wing incidence to the body x axis; None = 0.9 * CL_max / lift_slope (level flight at CL = 0.9 CL_max).
    wing_incidence_rad: float | None = None
    # CoP-to-CG distance per metre of rail travel (0.6 gives the paper's 0.03 m at the 0.05 m stroke).
    cop_cg_per_rail: float = 0.6
    # Elevator (FC2's FW pitch command, -1..+1) in forward flight: pitch moment = k * cmd * dynamic pressure,
    # N m per Pa at full command (an assumption: about 1 N m at 20 m/s, which moves the trimmed angle of attack by
    # k / (cop_cg * S * lift_slope) = 0.26 rad per unit command with the rail aft).
    elevator_moment_n_m_per_pa: float = 0.004
    # Aerodynamic rate damping in forward flight: moment = -k * airspeed * rate (N m per (m/s * rad/s)).
    ff_rate_damping_n_m_s2_rad: float = 0.01
    # A little roll/pitch air damping at all speeds (N m per rad/s), keeps an uncontrolled body bounded;
    # none on yaw, where the paper's yaw equation is exact.
    body_rate_damping_n_m_s_rad: float = 0.002
    # --- gust / headwind (the "gust" fault): wind added while the fault is active -----------------
    # wind = gust_mean + gust_amplitude * (1 - cos(2 pi t / period)) / 2 + turbulence, t since activation
    gust_mean_ned_m_s: tuple[float, float, float] = (-3.0, 0.0, 0.0)  # a 3 m/s headwind for a vehicle flying north
    gust_amplitude_ned_m_s: tuple[float, float, float] = (-3.0, 1.0, 0.0)
    gust_period_s: float = 4.0
    gust_turbulence_m_s: float = 0.5  # std-dev of a first-order (Dryden-like) turbulence per axis
    gust_turbulence_time_constant_s: float = 0.5
    # --- initial state ----------------------------------------------------------------------------
    initial_yaw_rad: float = 0.0

    def incidence_rad(self, lift_slope_per_rad: float, cl_max: float) -> float:
        if self.wing_incidence_rad is not None:
            return self.wing_incidence_rad
        return 0.9 * cl_max / lift_slope_per_rad

    def validate(self) -> None:
        """Raise ValueError naming the first setting that cannot work."""
        positive = {
            "table_radius_m": self.table_radius_m,
            "contact_stiffness_n_m": self.contact_stiffness_n_m,
            "cb_speed_at_max_thrust_rad_s": self.cb_speed_at_max_thrust_rad_s,
            "gust_period_s": self.gust_period_s,
            "gust_turbulence_time_constant_s": self.gust_turbulence_time_constant_s,
        }
        for name, value in positive.items():
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"PlantConfig.{name} must be positive and finite, got {value!r}")
        if self.table_height_m < 0.0:
            raise ValueError(f"PlantConfig.table_height_m must be >= 0, got {self.table_height_m!r}")
        if not self.latch_release_deg < self.latch_engage_deg - self.latch_engage_tol_deg:
            raise ValueError("PlantConfig.latch_release_deg must lie below the latch engage window")


# --- the boards' IMU (sim/px4/imu.py) ---------------------------------------------------------------------
_DEG = math.pi / 180.0
_G = GRAVITY_M_S2  # m/s^2 per g


@dataclass(frozen=True, slots=True)
class ImuConfig:
    """What one emulated board's IMU adds to the true specific force and body rates (sim/px4/imu.py).

    Defaults: a Pixhawk 6X-class IMU, the TDK ICM-42688-P (the 6X's first IMU; EKF2 uses one IMU at a time).
    White-noise densities are the datasheet's (TDK DS-000347 rev 1.7, low-noise mode: gyroscope 2.8 mdps/√Hz,
    accelerometer 70 µg/√Hz). The board's other IMUs are noisier (Bosch BMI088: gyroscope 0.014 °/s/√Hz, its
    datasheet BST-BMI088-DS001 rev 1.9 table 5), so these defaults are the optimistic end of the class.
    The datasheet states no in-run bias stability, so the bias figures are assumptions: a turn-on residual left
    after PX4's calibration (drawn once per seed, per axis) and a random walk sized so that over a 100 s
    correlation time it reaches an assumed bias instability (gyro 5 °/h, accelerometer 40 µg), i.e.
    walk = instability / sqrt(100 s). Vibration is not modelled here: whatever force ripple the plant has
    reaches the IMU through the specific force itself.
    """

    name: str = "ICM-42688-P"
    gyro_noise_density_rad_s_rt_hz: float = 2.8e-3 * _DEG  # DS-000347: 2.8 mdps/√Hz
    accel_noise_density_m_s2_rt_hz: float = 70e-6 * _G  # DS-000347: 70 µg/√Hz
    gyro_bias_turn_on_std_rad_s: float = 0.1 * _DEG  # assumption: residual after calibration, per axis
    accel_bias_turn_on_std_m_s2: float = 5e-3 * _G  # assumption: 5 mg residual after PX4's accel calibration
    gyro_bias_walk_rad_s_rt_s: float = 5.0 * _DEG / 3600.0 / 10.0  # assumption: 5 °/h over a 100 s correlation
    accel_bias_walk_m_s2_rt_s: float = 40e-6 * _G / 10.0  # assumption: 40 µg over a 100 s correlation

    def validate(self) -> None:
        """Raise ValueError naming the first figure that cannot work (negative or not finite)."""
        for name in self.__slots__:
            value = getattr(self, name)
            if isinstance(value, float) and not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"ImuConfig.{name} must be >= 0 and finite, got {value!r}")


PIXHAWK_6X_IMU = ImuConfig()
"""The default IMU of both emulated boards."""

IDEAL_IMU = ImuConfig(
    name="ideal",
    gyro_noise_density_rad_s_rt_hz=0.0,
    accel_noise_density_m_s2_rt_hz=0.0,
    gyro_bias_turn_on_std_rad_s=0.0,
    accel_bias_turn_on_std_m_s2=0.0,
    gyro_bias_walk_rad_s_rt_s=0.0,
    accel_bias_walk_m_s2_rt_s=0.0,
)
"""No noise and no bias: the estimator then sees the plant's exact increments (tests that need exact numbers)."""
