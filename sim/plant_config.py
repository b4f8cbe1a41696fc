"""Settings of the SIL plant that are not vehicle parameters: the room, ground contact, the model's
own assumptions (wing incidence, aerodynamic damping, latch geometry) and the gust profile.

Vehicle parameters (masses, inertias, aerodynamic coefficients, actuator limits) live in
``spero_onboard.core.params.VehicleParams`` and are never repeated here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
