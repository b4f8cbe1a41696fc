"""SPERO's physical parameters (SPEC section 1): the paper's tables and the project's assumptions.

One frozen dataclass shared by the sim's plant and the daemon's feedforward, so both read the same
numbers. Values the paper does not give are marked ``assumption`` and are configurable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from spero_onboard.core.ranges import Range, check_ranges

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True, slots=True)
class VehicleParams:
    # --- the paper's tables -------------------------------------------------------------------
    mass_kg: float = 2.727
    i_body_z_kg_m2: float = 0.0345
    i_rotor_z_kg_m2: float = 0.0016
    air_density_kg_m3: float = 1.225
    wing_cd: float = 0.05
    wing_cl: float = 0.87
    a_ref_m2: float = 0.056
    r_cop_m: float = 0.10  # rotation axis to wing centre of pressure
    wing_mass_kg: float = 0.34  # both wings
    rail_mass_kg: float = 0.51
    hover_rotor_speed_rad_s: float = 80.0
    rail_stroke_m: float = 0.05
    wing_flip_deg: float = 190.0
    max_cop_cg_ff_m: float = 0.03
    forward_transition_measured_s: float = 4.2
    backward_transition_measured_s: float = 3.8
    rotor_diameter_m: float = 0.588
    # --- assumptions (SPEC section 1, second table) --------------------------------------------
    cb_arm_m: float = 0.30  # axis to counterbalance thrust line
    cb_max_thrust_n: float = 8.0  # each
    motor_time_constant_s: float = 0.04  # counterbalance and quad motors
    quad_max_thrust_n: float = 10.0  # each
    quad_arm_m: float = 0.25
    quad_yaw_moment_m: float = 0.016  # yaw moment per newton of thrust
    rotor_torque_limit_n_m: float = 0.2  # main rotor motor, both signs (bidirectional ESC)
    rotor_accel_profile_rad_s2: float = 40.0  # +- constant acceleration / deceleration
    i_xx_kg_m2: float = 0.03
    i_yy_kg_m2: float = 0.03
    cb_tilt_slew_deg_s: float = 180.0 / 0.3
    cop_rail_slew_m_s: float = 0.05 / 0.5
    wing_flip_slew_deg_s: float = 190.0 / 0.6
    wing_area_ff_m2: float = 0.112  # 2 * A_ref
    lift_slope_per_rad: float = 4.5
    cl_max: float = 1.0
    cd0: float = 0.05
    cd_induced_k: float = 0.05  # CD = cd0 + k * CL^2
    body_cda_m2: float = 0.05

    def validate(self) -> list[str]:
        """``[physics]``: every value positive and within a range a 1-10 kg VTOL can have (the key and the fix)."""
        return check_ranges(self, "physics", _physics_ranges())

    # --- the paper's model, section IV ---------------------------------------------------------
    def rotor_drag_torque_n_m(self, omega_rad_s: float) -> float:
        """1/2 rho c_d A_ref r^3 omega^2, signed with omega (the drag opposes the spin)."""
        k = 0.5 * self.air_density_kg_m3 * self.wing_cd * self.a_ref_m2 * self.r_cop_m**3
        return k * omega_rad_s * abs(omega_rad_s)

    def rotor_lift_n(self, omega_rad_s: float) -> float:
        """1/2 rho c_l A_ref r^2 omega^2 (upwards)."""
        return 0.5 * self.air_density_kg_m3 * self.wing_cl * self.a_ref_m2 * self.r_cop_m**2 * omega_rad_s**2

    def d_yaw_n_m(self, omega_rad_s: float, alpha_rotor_rad_s2: float) -> float:
        """Yaw feedforward: I_rotor * alpha_rotor + rotor drag torque (paper eq. for d_yaw)."""
        return self.i_rotor_z_kg_m2 * alpha_rotor_rad_s2 + self.rotor_drag_torque_n_m(omega_rad_s)

    def d_alt_n(self, omega_rad_s: float) -> float:
        """Altitude feedforward: m g - rotor lift."""
        return self.mass_kg * GRAVITY_M_S2 - self.rotor_lift_n(omega_rad_s)

    @property
    def weight_n(self) -> float:
        return self.mass_kg * GRAVITY_M_S2

    def wing_trim_speed_m_s(self) -> float:
        """Airspeed at which the fixed wing at CL_max carries the full weight (about 20 m/s)."""
        return math.sqrt(2.0 * self.weight_n / (self.air_density_kg_m3 * self.wing_area_ff_m2 * self.cl_max))


def _physics_ranges() -> dict[str, Range]:
    def pos(hi: float, unit: str) -> Range:
        return Range(0.0, hi, unit, lo_open=True)

    return {
        "mass_kg": pos(50.0, "kg"),
        "i_body_z_kg_m2": pos(10.0, "kg m^2"),
        "i_rotor_z_kg_m2": pos(10.0, "kg m^2"),
        "air_density_kg_m3": Range(0.5, 1.5, "kg/m^3", why="sea level 1.225"),
        "wing_cd": pos(5.0, ""),
        "wing_cl": pos(5.0, ""),
        "a_ref_m2": pos(10.0, "m^2"),
        "r_cop_m": pos(5.0, "m"),
        "wing_mass_kg": pos(50.0, "kg"),
        "rail_mass_kg": pos(50.0, "kg"),
        "hover_rotor_speed_rad_s": pos(200.0, "rad/s"),
        "rail_stroke_m": pos(1.0, "m"),
        "wing_flip_deg": pos(360.0, "deg"),
        "max_cop_cg_ff_m": pos(1.0, "m"),
        "forward_transition_measured_s": pos(600.0, "s"),
        "backward_transition_measured_s": pos(600.0, "s"),
        "rotor_diameter_m": pos(10.0, "m"),
        "cb_arm_m": pos(5.0, "m"),
        "cb_max_thrust_n": pos(500.0, "N"),
        "motor_time_constant_s": pos(5.0, "s"),
        "quad_max_thrust_n": pos(500.0, "N"),
        "quad_arm_m": pos(5.0, "m"),
        "quad_yaw_moment_m": pos(1.0, "m"),
        "rotor_torque_limit_n_m": pos(50.0, "N m"),
        "rotor_accel_profile_rad_s2": pos(1000.0, "rad/s^2"),
        "i_xx_kg_m2": pos(10.0, "kg m^2"),
        "i_yy_kg_m2": pos(10.0, "kg m^2"),
        "cb_tilt_slew_deg_s": pos(10000.0, "deg/s"),
        "cop_rail_slew_m_s": pos(10.0, "m/s"),
        "wing_flip_slew_deg_s": pos(10000.0, "deg/s"),
        "wing_area_ff_m2": pos(20.0, "m^2"),
        "lift_slope_per_rad": pos(20.0, "/rad"),
        "cl_max": pos(5.0, ""),
        "cd0": pos(5.0, ""),
        "cd_induced_k": Range(0.0, 5.0),
        "body_cda_m2": Range(0.0, 10.0, "m^2"),
    }


PAPER = VehicleParams()
