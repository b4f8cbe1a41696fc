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
    "yaw-load",
)
"""Fault names ``Plant.set_fault`` accepts (the plant-level subset of the sim's fault list)."""


@dataclass(frozen=True, slots=True)
class PlantConfig:
    # --- room -----------------------------------------------------------------------------------
    table_height_m: float = 0.75  # table top above the floor; NED origin is on the floor under its centre
    table_radius_m: float = 1.0  # the table's footprint: support at table height within this radius
    cg_height_m: float = 0.10  # CG above the landing gear's contact point (assumption)
    # --- integration: RK4 steps of at most these (the stiff ground contact sets the first) -----------
    step_contact_s: float = 0.002  # while the gear is within contact_margin_m of a surface: 500 Hz
    step_air_s: float = 0.005  # clear of every surface: 200 Hz (nothing stiff in the air: motor lag 40 ms,
    # the rotor's once-per-revolution ripple 0.4 rad per step at 80 rad/s)
    # the contact steps start this far above a surface, plus twice the descent over the interval, so that no
    # interval integrated with air steps ends in contact
    contact_margin_m: float = 0.15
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
    # --- yaw load (the "yaw-load" fault): a step of external yaw moment at the plant's input ------------
    # The paper's own test of its yaw loop (its Fig. 4d: "a step disturbance at the input to the plant", which the
    # cascaded PI-PID rejects to a steady value and a single loop does not). Its size is not in the paper; this one
    # is chosen to test the daemon's loop, not FC2's: larger than the quads' yaw authority in VTOL hover (they carry
    # about 24.8 of the 26.7 N there, 6.2 of their 10 N each, so their yaw moment, 0.016 m per N of thrust
    # difference, saturates near 4 x 0.016 x 3.8 = 0.24 N m), far inside the counterbalances' (4.8 N m). Its sense
    # is the rotor motor's reaction (-yaw, FRD), the one the counterbalances push against (allocation/allocate.py
    # yaw_to_thrusts: their thrust is never negative).
    yaw_load_n_m: float = -0.4
    # --- initial state ----------------------------------------------------------------------------
    initial_yaw_rad: float = 0.0
    # --- the rig's disturbances: all off here (the ``ideal`` world); sim/profiles.py's ``room`` profile sets
    # them, each with its source or assumption. Evaluated once per step (held over it), never in _deriv's
    # branches, so the ideal world's arithmetic is unchanged bit for bit.
    # Indoor turbulence, Dryden-type: each NED component a first-order Gauss-Markov process of this std-dev
    # with the Dryden time constant L / V (V = the vehicle's airspeed, at least turbulence_min_speed_m_s: the
    # room air's own drift stands in for the airspeed when hovering).
    turbulence_sigma_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence_length_m: float = 2.0
    turbulence_min_speed_m_s: float = 0.5
    # Rotor drag (blade flapping / induced drag of the lifting rotors): a horizontal body force
    # -k * (quad thrust + rotor lift) * v_air (body x and y), k in s/m (N per N of thrust per m/s).
    rotor_drag_s_per_m: float = 0.0
    # The linear rotor-drag model holds at the speeds it is identified at (a few m/s); beyond this air speed the
    # force stays at its value there (an assumption: open-air flight at 20 m/s is not the room's).
    rotor_drag_max_air_speed_m_s: float = 5.0
    # The CG relative to the thrust centre (the rotor axis with the rail forward, the counterbalances' torque
    # centre and the quads' centre, which the design aligns; the mocap body's origin sits there too): the
    # quads' and rotor's lift then pitch/roll the body and the counterbalances' forward force yaws it.
    cg_offset_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Motor-to-motor mismatch: each motor's thrust (and the quads' yaw moment per thrust) times this.
    quad_thrust_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    quad_torque_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    cb_thrust_scale: tuple[float, float] = (1.0, 1.0)
    rotor_torque_scale: float = 1.0
    # The main rotor's once-per-revolution ripple: a mass imbalance (kg m: an in-plane force m e omega^2
    # turning with the rotor, at the hub rotor_hub_above_cg_m above the CG) and a lift asymmetry between the
    # two wings (a roll/pitch moment fraction * lift * r_cop turning with the rotor).
    rotor_imbalance_kg_m: float = 0.0
    rotor_hub_above_cg_m: float = 0.05
    rotor_lift_1p_fraction: float = 0.0
    # Thrust falls with the battery's voltage: v = 1 - battery_sag_per_s * (integral of the load) -
    # battery_load_sag * load (load = quad thrust / their maximum), thrust x v^2, the rotor motor's torque x v.
    battery_sag_per_s: float = 0.0
    battery_load_sag: float = 0.0

    @property
    def disturbed(self) -> bool:
        """Whether any of the rig's disturbances is on (False: the plant runs the ideal world's code path)."""
        return (
            any(x != 0.0 for x in self.turbulence_sigma_ned_m_s)
            or self.rotor_drag_s_per_m != 0.0
            or any(x != 0.0 for x in self.cg_offset_frd_m)
            or any(x != 1.0 for x in (*self.quad_thrust_scale, *self.quad_torque_scale, *self.cb_thrust_scale))
            or self.rotor_torque_scale != 1.0
            or self.rotor_imbalance_kg_m != 0.0
            or self.rotor_lift_1p_fraction != 0.0
            or self.battery_sag_per_s != 0.0
            or self.battery_load_sag != 0.0
        )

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
            "turbulence_length_m": self.turbulence_length_m,
            "turbulence_min_speed_m_s": self.turbulence_min_speed_m_s,
            "rotor_torque_scale": self.rotor_torque_scale,
            "rotor_drag_max_air_speed_m_s": self.rotor_drag_max_air_speed_m_s,
        }
        for name, values in (
            ("quad_thrust_scale", self.quad_thrust_scale),
            ("quad_torque_scale", self.quad_torque_scale),
            ("cb_thrust_scale", self.cb_thrust_scale),
        ):
            for i, v in enumerate(values):
                positive[f"{name}[{i}]"] = v
        for name, value in positive.items():
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"PlantConfig.{name} must be positive and finite, got {value!r}")
        non_negative = {
            "rotor_drag_s_per_m": self.rotor_drag_s_per_m,
            "rotor_imbalance_kg_m": self.rotor_imbalance_kg_m,
            "rotor_lift_1p_fraction": self.rotor_lift_1p_fraction,
            "battery_sag_per_s": self.battery_sag_per_s,
            "battery_load_sag": self.battery_load_sag,
            **{f"turbulence_sigma_ned_m_s[{i}]": v for i, v in enumerate(self.turbulence_sigma_ned_m_s)},
        }
        for name, value in non_negative.items():
            if not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"PlantConfig.{name} must be >= 0 and finite, got {value!r}")
        if not all(math.isfinite(v) for v in (*self.cg_offset_frd_m, self.rotor_hub_above_cg_m)):
            raise ValueError("PlantConfig.cg_offset_frd_m and rotor_hub_above_cg_m must be finite")
        if self.battery_load_sag >= 0.5:
            raise ValueError(f"PlantConfig.battery_load_sag must be below 0.5, got {self.battery_load_sag!r}")
        if self.table_height_m < 0.0:
            raise ValueError(f"PlantConfig.table_height_m must be >= 0, got {self.table_height_m!r}")
        if not self.latch_release_deg < self.latch_engage_deg - self.latch_engage_tol_deg:
            raise ValueError("PlantConfig.latch_release_deg must lie below the latch engage window")
        if not 0.0 < self.step_contact_s <= self.step_air_s <= 0.05:
            raise ValueError(
                f"PlantConfig: need 0 < step_contact_s <= step_air_s <= 0.05 s, got {self.step_contact_s!r}, "
                f"{self.step_air_s!r}"
            )
        if not (self.contact_margin_m >= 0.0 and math.isfinite(self.contact_margin_m)):
            raise ValueError(f"PlantConfig.contact_margin_m must be >= 0 and finite, got {self.contact_margin_m!r}")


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
