"""SPERO's physics for the SIL: a 6-DOF rigid body carrying a spinning (or locked) rotor, the
counterbalances, the quadcopter, the servos and the passive latch. Pure and fast.

World NED (origin on the floor under the table's centre, table top at z = -table_height_m), body FRD
at the CG. Yaw, rotor angle and rotor speed are positive in the rotor's spin direction, body +z
(clockwise seen from above). See sim/README.md for the model, its sign conventions and its limits.

State is kept in plain Python floats (a 15-float tuple integrated by RK4): at this size numpy's
per-call overhead costs more than the arithmetic. Actuator dynamics (motor lags, servo slews) are
advanced exactly once per step before the RK4 step and held constant over it (zero-order hold).
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import replace

from sim.interfaces import PlantInputs, PlantTruth
from sim.plant_config import PLANT_FAULTS, PlantConfig
from spero_onboard.core.params import GRAVITY_M_S2, PAPER, VehicleParams

_State = tuple[float, float, float, float, float, float, float, float, float, float, float, float, float, float, float]
_TWO_PI = 2.0 * math.pi
DISTURB_PERIOD_S = 0.01  # the rig's slow disturbances (battery, turbulence, mismatch) update every 10 ms
_INV_SQRT2 = 1.0 / math.sqrt(2.0)


_DIAG_NAMES = (
    "rotor_lift_n",
    "rotor_drag_torque_n_m",
    "rotor_motor_torque_n_m",
    "rotor_abs_speed_rad_s",
    "wing_lift_n",
    "wing_drag_n",
    "alpha_eff_rad",
    "ff_active",
    "cb_yaw_torque_n_m",
    "cb_forward_force_n",
    "quad_yaw_torque_n_m",
    "contact_normal_n",
    "support_z_m",
    "wind_n_m_s",
    "wind_e_m_s",
    "wind_d_m_s",
    "cop_cg_m",
    "angular_momentum_z_kg_m2_s",
)
"""Keys of ``PlantTruth.extras``, in the order ``_deriv`` records them."""
LIGHT_DIAG_NAMES = ("rotor_motor_torque_n_m", "cb_yaw_torque_n_m", "quad_yaw_torque_n_m", "contact_normal_n")
"""The keys of ``truth(diagnostics=False).extras``."""


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _slew(current: float, target: float, max_step: float) -> float:
    d = target - current
    if d > max_step:
        return current + max_step
    if d < -max_step:
        return current - max_step
    return target


def _wrap_pi(a: float) -> float:
    """Wrap to [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


def _rk4_combine(s0: _State, k1: _State, k2: _State, k3: _State, k4: _State, *, h6: float) -> _State:
    """s0 + h/6 (k1 + 2 k2 + 2 k3 + k4) per component (that exact operation order), the quaternion
    renormalised and the rotor angle wrapped."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14 = s0
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11, b12, b13, b14 = k1
    c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c12, c13, c14 = k2
    d0, d1, d2, d3, d4, d5, d6, d7, d8, d9, d10, d11, d12, d13, d14 = k3
    e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11, e12, e13, e14 = k4
    qw = a6 + h6 * (b6 + 2.0 * c6 + 2.0 * d6 + e6)
    qx = a7 + h6 * (b7 + 2.0 * c7 + 2.0 * d7 + e7)
    qy = a8 + h6 * (b8 + 2.0 * c8 + 2.0 * d8 + e8)
    qz = a9 + h6 * (b9 + 2.0 * c9 + 2.0 * d9 + e9)
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return (
        a0 + h6 * (b0 + 2.0 * c0 + 2.0 * d0 + e0),
        a1 + h6 * (b1 + 2.0 * c1 + 2.0 * d1 + e1),
        a2 + h6 * (b2 + 2.0 * c2 + 2.0 * d2 + e2),
        a3 + h6 * (b3 + 2.0 * c3 + 2.0 * d3 + e3),
        a4 + h6 * (b4 + 2.0 * c4 + 2.0 * d4 + e4),
        a5 + h6 * (b5 + 2.0 * c5 + 2.0 * d5 + e5),
        qw * n,
        qx * n,
        qy * n,
        qz * n,
        a10 + h6 * (b10 + 2.0 * c10 + 2.0 * d10 + e10),
        a11 + h6 * (b11 + 2.0 * c11 + 2.0 * d11 + e11),
        a12 + h6 * (b12 + 2.0 * c12 + 2.0 * d12 + e12),
        (a13 + h6 * (b13 + 2.0 * c13 + 2.0 * d13 + e13) + math.pi) % _TWO_PI - math.pi,
        a14 + h6 * (b14 + 2.0 * c14 + 2.0 * d14 + e14),
    )


class Plant:
    """The vehicle. ``step(inputs, dt_s)`` advances it; ``truth()`` reads it.

    Inputs are sampled at each ``step`` and held over it. Faults are plant-level (see PLANT_FAULTS).
    """

    def __init__(self, params: VehicleParams = PAPER, cfg: PlantConfig | None = None, seed: int = 0) -> None:
        cfg = cfg if cfg is not None else PlantConfig()
        cfg.validate()
        self.params = params
        self.cfg = cfg
        self._rng = random.Random(seed)
        p = params
        # --- constants of the model, derived once -------------------------------------------------
        self._m = p.mass_kg
        self._inv_m = 1.0 / p.mass_kg
        self._weight = p.mass_kg * GRAVITY_M_S2
        self._ixx, self._iyy, self._izz, self._ir = p.i_xx_kg_m2, p.i_yy_kg_m2, p.i_body_z_kg_m2, p.i_rotor_z_kg_m2
        self._i_diffs = (self._iyy - self._izz, self._izz - self._ixx, self._ixx - self._iyy)
        self._table_z = -cfg.table_height_m  # the table top (NED z), its radius squared, and where it matters
        self._table_r2 = cfg.table_radius_m * cfg.table_radius_m
        self._table_z_near = self._table_z + 0.2
        rho = p.air_density_kg_m3
        self._k_rotor_lift = 0.5 * rho * p.wing_cl * p.a_ref_m2 * p.r_cop_m**2
        self._k_rotor_drag = 0.5 * rho * p.wing_cd * p.a_ref_m2 * p.r_cop_m**3
        self._k_body_drag = 0.5 * rho * p.body_cda_m2
        self._k_wing = 0.5 * rho * p.wing_area_ff_m2
        self._incidence = cfg.incidence_rad(p.lift_slope_per_rad, p.cl_max)
        self._cl_trim = _clip(p.lift_slope_per_rad * self._incidence, -p.cl_max, p.cl_max)
        self._quad_d = p.quad_arm_m * _INV_SQRT2  # x/y offset of each quad motor in the quad-x layout
        self._cb_speed_k = cfg.cb_speed_at_max_thrust_rad_s / math.sqrt(p.cb_max_thrust_n)
        self._dt_cached = -1.0
        self._lag_a = 0.0
        self._faults: set[str] = set()
        self._targets_for: PlantInputs | None = None  # the inputs _targets was computed for
        self._targets: tuple[float, ...] = ()
        self._slew_steps = (0.0, 0.0, 0.0)
        self._tilt_trig_for = (math.nan, math.nan)  # the tilt angles _tilt_trig holds sin, cos of
        self._tilt_trig = (0.0, 1.0, 0.0, 1.0)
        self._last_good = PlantInputs()
        self.bad_inputs = 0  # steps whose inputs had non-finite fields (held at the last good value)
        self.last_bad_input = ""
        self._wind_base: tuple[float, float, float] = (0.0, 0.0, 0.0)
        # the rig's disturbances (PlantConfig, sim/profiles.py); their own random stream, so the gust fault's
        # draws (and so every flight of the ideal world) are unchanged
        self._disturbed = cfg.disturbed
        self._drng = random.Random(f"plant-disturbances-{seed}")
        self.reset_pose()

    # ------------------------------------------------------------------------------------------------
    # set-up and faults

    def reset_pose(
        self,
        pos_ned_m: Sequence[float] | None = None,
        *,
        yaw_rad: float | None = None,
        vel_ned_m_s: Sequence[float] = (0.0, 0.0, 0.0),
        rotor_speed_rad_s: float = 0.0,
        wing_flip_deg: float = 0.0,
        wing_latched: bool = False,
        cop_rail_m: float = 0.0,
        q_frd_to_ned_wxyz: Sequence[float] | None = None,
        t_s: float = 0.0,
    ) -> None:
        """Put the vehicle at rest (default: landed on the table at the room origin, yaw from config).

        Every actuator state is reset to match (motors stopped unless a rotor speed is given, servos at
        the given angles, tilts at 0 = forward). A full attitude quaternion overrides ``yaw_rad``.
        """
        cfg, p = self.cfg, self.params
        if pos_ned_m is None:
            # resting on the table top, spring sag included so the start is an equilibrium
            z0 = -cfg.table_height_m - cfg.cg_height_m + self._weight / cfg.contact_stiffness_n_m
            pos = (0.0, 0.0, z0)
        else:
            if len(pos_ned_m) != 3:
                raise ValueError(f"reset_pose: pos_ned_m needs 3 values, got {len(pos_ned_m)}")
            pos = (float(pos_ned_m[0]), float(pos_ned_m[1]), float(pos_ned_m[2]))
        yaw = cfg.initial_yaw_rad if yaw_rad is None else yaw_rad
        v = (float(vel_ned_m_s[0]), float(vel_ned_m_s[1]), float(vel_ned_m_s[2]))
        if q_frd_to_ned_wxyz is None:
            q = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
        else:
            n = math.sqrt(sum(float(c) * float(c) for c in q_frd_to_ned_wxyz))
            if len(q_frd_to_ned_wxyz) != 4 or not n > 0.0 or not math.isfinite(n):
                raise ValueError(f"reset_pose: q_frd_to_ned_wxyz must be 4 finite values, got {q_frd_to_ned_wxyz!r}")
            q = tuple(float(c) / n for c in q_frd_to_ned_wxyz)  # type: ignore[assignment]
        self._s: _State = (
            pos[0], pos[1], pos[2], v[0], v[1], v[2],
            q[0], q[1], q[2], q[3],
            0.0, 0.0, 0.0,
            0.0, float(rotor_speed_rad_s),
        )  # fmt: skip
        self._t = t_s
        self._rotor_accel = 0.0
        self._tau_motor = p.rotor_drag_torque_n_m(rotor_speed_rad_s)  # a spinning start holds its speed
        self._cb_thrust_l = 0.0
        self._cb_thrust_r = 0.0
        self._cb_tilt_l = 0.0
        self._cb_tilt_r = 0.0
        self._rail = _clip(cop_rail_m, 0.0, p.rail_stroke_m)
        self._flip = float(wing_flip_deg)
        self._latched = wing_latched
        self._quad = [0.0, 0.0, 0.0, 0.0]
        self._gust_t0 = 0.0
        self._turb = [0.0, 0.0, 0.0]
        self._room_turb = [0.0, 0.0, 0.0]  # the room's turbulence (NED, m/s)
        self._load_integral_s = 0.0  # integral of the battery's load (1 = full quad thrust)
        self.supply_fraction = 1.0  # the battery's voltage over its full-charge value
        self._xf = (0.0, 0.0, 0.0)  # the disturbances' force (NED, N) and moment (body FRD, N m), held per step
        self._xm = (0.0, 0.0, 0.0)
        self._dsteps = 0  # steps since the reset
        self._dsince = 0.0  # time since the slow disturbances' last update (every DISTURB_PERIOD_S)
        self._dscale = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
        self._last_normal_n = 0.0
        self._diag: tuple[float, ...] = ()
        self._update_step_constants(PlantInputs())
        self._dirty = True

    def set_fault(self, name: str, active: bool) -> None:
        if name not in PLANT_FAULTS:
            raise ValueError(f"unknown plant fault {name!r}; known: {', '.join(PLANT_FAULTS)}")
        self._targets_for = None  # the actuator targets depend on the faults
        if active:
            if name == "gust" and name not in self._faults:
                self._gust_t0 = self._t
                self._turb = [0.0, 0.0, 0.0]
            self._faults.add(name)
        else:
            self._faults.discard(name)
            if name == "latch-fails":
                pass  # the flip may now reach the engage angle again
        if name == "latch-fails" and active:
            self._latched = False

    def faults(self) -> frozenset[str]:
        return frozenset(self._faults)

    def set_wind(self, wind_ned_m_s: Sequence[float]) -> None:
        """Steady wind (air velocity over the ground, NED). The gust fault adds to it."""
        if len(wind_ned_m_s) != 3 or not all(math.isfinite(float(x)) for x in wind_ned_m_s):
            raise ValueError(f"set_wind: need 3 finite values, got {wind_ned_m_s!r}")
        self._wind_base = (float(wind_ned_m_s[0]), float(wind_ned_m_s[1]), float(wind_ned_m_s[2]))

    @property
    def t_s(self) -> float:
        return self._t

    # ------------------------------------------------------------------------------------------------
    # stepping

    def advance(self, inputs: PlantInputs, dt_s: float) -> int:
        """Integrate over ``dt_s`` with ``inputs`` held: equal RK4 steps of at most ``cfg.step_contact_s`` while
        the gear is near a surface (the stiff contact), else of at most ``cfg.step_air_s``. Returns the steps."""
        cfg = self.cfg
        near = self.clearance_m() < cfg.contact_margin_m + 2.0 * max(0.0, self._s[5]) * dt_s
        n = max(1, math.ceil(dt_s / (cfg.step_contact_s if near else cfg.step_air_s) - 1e-9))
        h = dt_s / n
        step = self.step
        for _ in range(n):
            step(inputs, h)
        return n

    def clearance_m(self) -> float:
        """Height of the gear's contact point above the surface under it (the table within its radius, else the
        floor); negative in contact. The same surfaces as the contact in ``_deriv``."""
        px, py, pz = self._s[0], self._s[1], self._s[2]
        zc = pz + self.cfg.cg_height_m
        over_table = px * px + py * py <= self._table_r2 and zc < self._table_z_near
        return (self._table_z if over_table else 0.0) - zc

    def step(self, inputs: PlantInputs, dt_s: float) -> None:
        if not dt_s > 0.0:
            raise ValueError(f"Plant.step: dt_s must be positive, got {dt_s!r}")
        u = inputs
        if u is not self._last_good:  # the last good inputs are finite (a runner holds one over a tick)
            qt = u.quad_throttle
            total = (
                u.rotor_esc + u.cb_throttle_left + u.cb_throttle_right + u.cb_tilt_left + u.cb_tilt_right + u.cop_rail
            ) + (u.wing_flip_target_deg + qt[0] + qt[1] + qt[2] + qt[3] + u.fw_elevator)
            if not math.isfinite(total):  # a physical actuator cannot take NaN: hold the last good value
                u = self._sanitise(u)
            self._last_good = u
        self._advance_actuators(u, dt_s)
        self._update_step_constants(u)
        s0 = self._s
        h = dt_s
        hh = 0.5 * h
        d = self._deriv
        # classic RK4; each stage's state s0 + c k is formed inside _deriv (no per-stage tuple)
        k1 = d(s0)
        k2 = d(s0, k1, hh)
        k3 = d(s0, k2, hh)
        k4 = d(s0, k3, h)
        self._s = _rk4_combine(s0, k1, k2, k3, k4, h6=h / 6.0)
        self._rotor_accel = (self._s[14] - s0[14]) / h
        self._t += h
        self._dirty = True  # truth() evaluates the diagnostics and contact at the new state on demand

    def _sanitise(self, u: PlantInputs) -> PlantInputs:
        """Replace each non-finite field by the last good input's, count it and say which."""
        good = self._last_good
        fixed: dict[str, object] = {}
        for name in PlantInputs.__slots__:
            value = getattr(u, name)
            if name == "quad_throttle":
                prev = good.quad_throttle
                new = tuple(v if math.isfinite(v) else prev[i] for i, v in enumerate(value))
                if new != value:
                    fixed[name] = new
            elif not math.isfinite(value):
                fixed[name] = getattr(good, name)
        self.bad_inputs += 1
        self.last_bad_input = f"t={self._t:.3f}s non-finite PlantInputs field(s) {', '.join(sorted(fixed))}: held"
        return replace(u, **fixed)  # type: ignore[arg-type]

    def _actuator_targets(self, u: PlantInputs) -> tuple[float, ...]:
        """What each actuator is driven towards under ``u`` and the current faults (cached per inputs
        object: the runner holds one PlantInputs over a tick's sub-steps). NaN: that actuator is stuck."""
        p, cfg, faults = self.params, self.cfg, self._faults
        cbmax = p.cb_max_thrust_n
        qt = u.quad_throttle
        tr = 0.0 if "cb-esc-dead" in faults else (_clip(u.cb_throttle_right, -1.0, 1.0) + 1.0) * 0.5 * cbmax
        tilt_stuck = "cb-tilt-stuck" in faults
        hi = cfg.latch_fails_stop_deg if "latch-fails" in faults else cfg.flip_max_deg
        targets = (
            _clip(u.rotor_esc, -1.0, 1.0) * p.rotor_torque_limit_n_m,
            (_clip(u.cb_throttle_left, -1.0, 1.0) + 1.0) * 0.5 * cbmax,
            tr,
            _clip(qt[0], 0.0, 1.0),
            _clip(qt[1], 0.0, 1.0),
            _clip(qt[2], 0.0, 1.0),
            _clip(qt[3], 0.0, 1.0),
            math.nan if tilt_stuck else _clip(u.cb_tilt_left, -1.0, 1.0) * 90.0,
            math.nan if tilt_stuck else _clip(u.cb_tilt_right, -1.0, 1.0) * 90.0,
            math.nan if "cop-rail-stall" in faults else (_clip(u.cop_rail, -1.0, 1.0) + 1.0) * 0.5 * p.rail_stroke_m,
            math.nan if "flip-not-done" in faults else _clip(u.wing_flip_target_deg, cfg.flip_min_deg, hi),
        )
        self._targets_for = u
        self._targets = targets
        return targets

    def _advance_actuators(self, u: PlantInputs, dt: float) -> None:
        p, cfg, faults = self.params, self.cfg, self._faults
        if dt != self._dt_cached:
            self._dt_cached = dt
            self._lag_a = math.exp(-dt / p.motor_time_constant_s)
            self._slew_steps = (p.cb_tilt_slew_deg_s * dt, p.cop_rail_slew_m_s * dt, p.wing_flip_slew_deg_s * dt)
        a = self._lag_a
        b = 1.0 - a
        tg = self._targets if u is self._targets_for else self._actuator_targets(u)
        tau_cmd, tl, tr, c0, c1, c2, c3, tilt_l, tilt_r, rail, flip = tg
        qmax = p.quad_max_thrust_n
        q = self._quad
        if self._disturbed:  # battery sag and motor mismatch scale the targets (factors updated every 10 ms)
            n = self._dsteps
            self._dsteps = n + 1
            if n == 0 or self._dsince >= DISTURB_PERIOD_S - 1e-9:
                self._disturb_slow(dt if n == 0 else self._dsince, qmax)
                self._dsince = 0.0
            self._dsince += dt
            ks = self._dscale
            self._tau_motor = a * self._tau_motor + b * tau_cmd * ks[0]
            self._cb_thrust_l = a * self._cb_thrust_l + b * tl * ks[1]
            self._cb_thrust_r = a * self._cb_thrust_r + b * tr * ks[2]
            q[0] = a * q[0] + b * c0 * ks[3]
            q[1] = a * q[1] + b * c1 * ks[4]
            q[2] = a * q[2] + b * c2 * ks[5]
            q[3] = a * q[3] + b * c3 * ks[6]
        else:
            # main rotor motor torque (bidirectional ESC), counterbalance thrusts, quads: first-order lags
            self._tau_motor = a * self._tau_motor + b * tau_cmd
            self._cb_thrust_l = a * self._cb_thrust_l + b * tl
            self._cb_thrust_r = a * self._cb_thrust_r + b * tr
            q[0] = a * q[0] + b * c0 * qmax
            q[1] = a * q[1] + b * c1 * qmax
            q[2] = a * q[2] + b * c2 * qmax
            q[3] = a * q[3] + b * c3 * qmax
        # servos: finite slew (a NaN target: stuck by a fault)
        step_tilt, step_rail, step_flip = self._slew_steps
        if not math.isnan(tilt_l):
            self._cb_tilt_l = _slew(self._cb_tilt_l, tilt_l, step_tilt)
            self._cb_tilt_r = _slew(self._cb_tilt_r, tilt_r, step_tilt)
        if not math.isnan(rail):
            self._rail = _slew(self._rail, rail, step_rail)
        if not math.isnan(flip):
            self._flip = _slew(self._flip, flip, step_flip)
        # the passive latch
        if self._latched:
            if self._flip < cfg.latch_release_deg:
                self._latched = False
        elif "latch-fails" not in faults and abs(self._flip - cfg.latch_engage_deg) <= cfg.latch_engage_tol_deg:
            self._latched = True
        # gust turbulence (seeded), only while the gust fault is on
        if "gust" in faults and cfg.gust_turbulence_m_s > 0.0:
            ta = math.exp(-dt / cfg.gust_turbulence_time_constant_s)
            sig = cfg.gust_turbulence_m_s * math.sqrt(1.0 - ta * ta)
            g = self._rng.gauss
            tb = self._turb
            for i in range(3):
                tb[i] = ta * tb[i] + sig * g(0.0, 1.0)

    def _disturb_slow(self, dt: float, qmax: float) -> None:
        """The rig's slow disturbances, every DISTURB_PERIOD_S (``dt``: the time since the last update):
        battery sag (the load's integral) into the motors' scale factors, and the room's turbulence (a
        first-order Dryden-type filter per axis; its time constant is seconds, 10 ms updates resolve it)."""
        cfg = self.cfg
        q = self._quad
        load = (q[0] + q[1] + q[2] + q[3]) / (4.0 * qmax)
        self._load_integral_s += load * dt
        v = 1.0 - cfg.battery_sag_per_s * self._load_integral_s - cfg.battery_load_sag * load
        v = 0.5 if v < 0.5 else v
        self.supply_fraction = v
        v2 = v * v
        qs, cs = cfg.quad_thrust_scale, cfg.cb_thrust_scale
        self._dscale = (
            cfg.rotor_torque_scale * v,
            cs[0] * v2,
            cs[1] * v2,
            qs[0] * v2 * qmax,
            qs[1] * v2 * qmax,
            qs[2] * v2 * qmax,
            qs[3] * v2 * qmax,
        )
        sig = cfg.turbulence_sigma_ned_m_s
        if sig[0] > 0.0 or sig[1] > 0.0 or sig[2] > 0.0:
            st = self._s
            speed = math.sqrt(st[3] * st[3] + st[4] * st[4] + st[5] * st[5])
            vmin = cfg.turbulence_min_speed_m_s
            ta = math.exp(-dt * (speed if speed > vmin else vmin) / cfg.turbulence_length_m)
            k = math.sqrt(1.0 - ta * ta)
            g = self._drng.gauss
            tb = self._room_turb
            tb[0] = ta * tb[0] + sig[0] * k * g(0.0, 1.0)
            tb[1] = ta * tb[1] + sig[1] * k * g(0.0, 1.0)
            tb[2] = ta * tb[2] + sig[2] * k * g(0.0, 1.0)

    def _disturbance_loads(self) -> None:
        """The disturbances' force (NED) and moment (body) over the next step, from the state at its start:
        the CG offset's lever on the lift and the counterbalances' forward force, rotor drag in the air, the
        rotor's once-per-revolution imbalance force and lift asymmetry. Quad yaw mismatch is in the mixer."""
        cfg = self.cfg
        s = self._s
        omega = s[12] + s[14]
        lift = self._k_rotor_lift * omega * omega
        thrust = self._quad_total + lift
        cgx, cgy, cgz = cfg.cg_offset_frd_m
        # lift acts at the thrust centre, (-cgx, -cgy) from the CG; the forward force at (.., -cgy, -cgz)
        mx = cgy * thrust
        my = -cgx * thrust - cgz * self._cb_fwd
        mz = cgy * self._cb_fwd
        qw, qx, qy, qz = s[6], s[7], s[8], s[9]
        r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
        r01 = 2.0 * (qx * qy - qw * qz)
        r10 = 2.0 * (qx * qy + qw * qz)
        r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
        r20 = 2.0 * (qx * qz - qw * qy)
        r21 = 2.0 * (qy * qz + qw * qx)
        wn, we, wd = self._wind_now
        an, ae, ad = s[3] - wn, s[4] - we, s[5] - wd
        kd = cfg.rotor_drag_s_per_m * thrust
        ub = r00 * an + r10 * ae + r20 * ad
        vb = r01 * an + r11 * ae + r21 * ad
        sp2 = ub * ub + vb * vb
        vmax = cfg.rotor_drag_max_air_speed_m_s
        if sp2 > vmax * vmax:  # beyond the linear model's range the force stays at its value there
            kd *= vmax / math.sqrt(sp2)
        fx = -kd * ub
        fy = -kd * vb
        if cfg.rotor_imbalance_kg_m > 0.0 or cfg.rotor_lift_1p_fraction > 0.0:
            c, sn = math.cos(s[13]), math.sin(s[13])
            f1 = cfg.rotor_imbalance_kg_m * omega * omega
            fx += f1 * c
            fy += f1 * sn
            h = cfg.rotor_hub_above_cg_m
            m1 = cfg.rotor_lift_1p_fraction * lift * self.params.r_cop_m
            mx += h * f1 * sn + m1 * c
            my += -h * f1 * c + m1 * sn
        self._xf = (r00 * fx + r01 * fy, r10 * fx + r11 * fy, r20 * fx + r21 * fy)
        self._xm = (mx, my, mz)

    def _wind(self) -> tuple[float, float, float]:
        wx, wy, wz = self._wind_base
        if self._disturbed:
            tb = self._room_turb
            wx, wy, wz = wx + tb[0], wy + tb[1], wz + tb[2]
        if "gust" in self._faults:
            cfg = self.cfg
            shape = 0.5 * (1.0 - math.cos(_TWO_PI * (self._t - self._gust_t0) / cfg.gust_period_s))
            m, amp, tb = cfg.gust_mean_ned_m_s, cfg.gust_amplitude_ned_m_s, self._turb
            wx += m[0] + amp[0] * shape + tb[0]
            wy += m[1] + amp[1] * shape + tb[1]
            wz += m[2] + amp[2] * shape + tb[2]
        return wx, wy, wz

    def _update_step_constants(self, u: PlantInputs) -> None:
        """Everything that is held over one step: actuator forces and moments, wind, the wing's mode."""
        p, cfg = self.params, self.cfg
        q0, q1, q2, q3 = self._quad
        d = self._quad_d
        self._quad_total = q0 + q1 + q2 + q3
        # motor i at (x, y) in FRD: roll = -y T, pitch = +x T. 0 FR(+,+) 1 RL(-,-) 2 FL(+,-) 3 RR(-,+)
        self._quad_roll = d * (-q0 + q1 + q2 - q3)
        self._quad_pitch = d * (q0 - q1 + q2 - q3)
        # 0, 1 spin CCW seen from above: their reaction turns the body CW = +yaw (FRD z); 2, 3 the opposite
        if self._disturbed:
            ks = cfg.quad_torque_scale
            self._quad_yaw = p.quad_yaw_moment_m * (q0 * ks[0] + q1 * ks[1] - q2 * ks[2] - q3 * ks[3])
        else:
            self._quad_yaw = p.quad_yaw_moment_m * (q0 + q1 - q2 - q3)
        tilts = (self._cb_tilt_l, self._cb_tilt_r)
        if tilts != self._tilt_trig_for:  # the servos rest most of the time: their sines and cosines with them
            self._tilt_trig_for = tilts
            self._tilt_trig = (
                math.sin(math.radians(tilts[0])),
                math.cos(math.radians(tilts[0])),
                math.sin(math.radians(tilts[1])),
                math.cos(math.radians(tilts[1])),
            )
        sl, cl, sr, cr = self._tilt_trig
        self._cb_fwd = self._cb_thrust_l * cl + self._cb_thrust_r * cr
        self._cb_yaw = p.cb_arm_m * (self._cb_thrust_l * sl + self._cb_thrust_r * sr)
        # the actuators' yaw moment held over the step, and the yaw-load fault's (none: the same bits as before it)
        self._yaw_held = self._quad_yaw + self._cb_yaw
        if "yaw-load" in self._faults:
            self._yaw_held += cfg.yaw_load_n_m
        tau = self._tau_motor
        if "rotor-fails-to-stop" in self._faults and tau < 0.0:
            tau = 0.0  # braking is ineffective: the rotor only coasts on its drag
        self._tau_eff = tau
        self._wind_now = self._wind()
        s = self._s
        self._ff_active = (
            self._latched and abs(s[14]) <= cfg.ff_max_rotor_speed_rad_s and abs(s[13]) <= cfg.ff_max_rotor_angle_rad
        )
        self._cop_cg = cfg.cop_cg_per_rail * self._rail
        # elevator moment per (0.5 rho V^2 S) of the wing, so _deriv scales it by the wing's qs
        fw = u.fw_elevator
        elev = cfg.elevator_moment_n_m_per_pa * (-1.0 if fw < -1.0 else 1.0 if fw > 1.0 else fw)
        self._elev_per_qs = elev / p.wing_area_ff_m2
        if self._disturbed:
            self._disturbance_loads()

    def _deriv(self, s: _State, k: _State | None = None, c: float = 0.0, record: bool = False) -> _State:
        """The state's time derivative at ``s`` (with ``k``: at the RK4 stage state ``s + c k``)."""
        if k is None:
            px, py, pz, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr, _phi, wrot = s
        else:
            px, py, pz, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr, _phi, wrot = s
            kpx, kpy, kpz, kvx, kvy, kvz, kqw, kqx, kqy, kqz, kwp, kwq, kwr, _kphi, kwrot = k
            px = px + c * kpx
            py = py + c * kpy
            pz = pz + c * kpz
            vx = vx + c * kvx
            vy = vy + c * kvy
            vz = vz + c * kvz
            qw = qw + c * kqw
            qx = qx + c * kqx
            qy = qy + c * kqy
            qz = qz + c * kqz
            wp = wp + c * kwp
            wq = wq + c * kwq
            wr = wr + c * kwr
            wrot = wrot + c * kwrot
        cfg = self.cfg
        # rotation body FRD -> NED (the body y column is not needed: no side force is modelled)
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx_, wy_, wz_ = qw * qx, qw * qy, qw * qz
        r00 = 1.0 - 2.0 * (yy + zz)
        r02 = 2.0 * (xz + wy_)
        r10 = 2.0 * (xy + wz_)
        r12 = 2.0 * (yz - wx_)
        r20 = 2.0 * (xz - wy_)
        r21 = 2.0 * (yz + wx_)
        r22 = 1.0 - 2.0 * (xx + yy)
        # air-relative velocity
        wn, we, wd = self._wind_now
        an, ae, ad = vx - wn, vy - we, vz - wd
        # rotor spin relative to the air (body yaw rate + rotor rate relative to the body)
        omega = wr + wrot
        rotor_lift = self._k_rotor_lift * omega * omega
        rotor_drag = self._k_rotor_drag * omega * abs(omega)
        # body-frame forces
        fbx = self._cb_fwd
        fbz = -(self._quad_total + rotor_lift)
        m_pitch = -self._cop_cg * rotor_lift  # rotor lift acts on the rotor axis, cop_cg aft of the CG
        air2 = an * an + ae * ae + ad * ad
        airspeed = math.sqrt(air2)
        wing_lift = wing_drag = alpha = 0.0
        if self._ff_active:
            ub = r00 * an + r10 * ae + r20 * ad
            wb = r02 * an + r12 * ae + r22 * ad
            vxz = math.sqrt(ub * ub + wb * wb)
            if vxz > 0.1:
                p = self.params
                alpha = math.atan2(wb, ub) + self._incidence
                cl_ = p.lift_slope_per_rad * alpha
                cl_ = -p.cl_max if cl_ < -p.cl_max else p.cl_max if cl_ > p.cl_max else cl_
                qs = self._k_wing * vxz * vxz
                wing_lift = qs * cl_
                wing_drag = qs * (p.cd0 + p.cd_induced_k * cl_ * cl_)
                inv = 1.0 / vxz
                fbx += (wing_lift * wb - wing_drag * ub) * inv
                fbz += (-wing_lift * ub - wing_drag * wb) * inv
                # static margin: the CoP aft of the CG restores towards the trimmed angle of attack
                m_pitch += -self._cop_cg * (wing_lift - qs * self._cl_trim)
                m_pitch += self._elev_per_qs * qs  # the elevator: authority proportional to dynamic pressure
        # world forces
        kd = self._k_body_drag * airspeed
        fn = r00 * fbx + r02 * fbz - kd * an
        fe = r10 * fbx + r12 * fbz - kd * ae
        fd = r20 * fbx + r22 * fbz - kd * ad + self._weight
        if self._disturbed:
            xf = self._xf
            fn += xf[0]
            fe += xf[1]
            fd += xf[2]
        # ground contact at the gear, below the CG
        zc = pz + cfg.cg_height_m
        zt = self._table_z
        zs = zt if (px * px + py * py <= self._table_r2 and zc < self._table_z_near) else 0.0
        pen = zc - zs
        tx = ty = tz = 0.0
        normal = 0.0
        if pen > 0.0:
            normal = cfg.contact_stiffness_n_m * pen + cfg.contact_damping_n_s_m * vz
            if normal > 0.0:
                fd -= normal
                cv = cfg.friction_viscous_n_s_m
                ffx, ffy = -cv * vx, -cv * vy
                fmax = cfg.friction_mu * normal
                fmag2 = ffx * ffx + ffy * ffy
                if fmag2 > fmax * fmax:
                    sc = fmax / math.sqrt(fmag2)
                    ffx *= sc
                    ffy *= sc
                fn += ffx
                fe += ffy
                share = normal / self._weight
                share = 1.0 if share > 1.0 else share
                kt, ct = cfg.ground_tilt_stiffness_n_m_rad, cfg.ground_tilt_damping_n_m_s_rad
                tx = share * (-kt * r21 - ct * wp)
                ty = share * (kt * r20 - ct * wq)
                tzmax = cfg.friction_mu * normal * cfg.gear_radius_m
                tz = -cfg.ground_yaw_damping_n_m_s_rad * wr
                tz = -tzmax if tz < -tzmax else tzmax if tz > tzmax else tz
            else:
                normal = 0.0
        # moments (body FRD)
        # rate damping: a little on roll/pitch always; yaw only from the fixed wing in forward flight,
        # so the paper's yaw equation holds exactly in VTOL and the transitions
        damp = cfg.body_rate_damping_n_m_s_rad
        damp_yaw = 0.0
        if self._ff_active:
            damp_yaw = cfg.ff_rate_damping_n_m_s2_rad * airspeed
            damp += damp_yaw
        h_rotor = self._ir * omega
        ixx, iyy, izz = self._ixx, self._iyy, self._izz
        i_yz, i_zx, i_xy = self._i_diffs  # (iyy - izz), (izz - ixx), (ixx - iyy)
        tau_m = self._tau_eff
        if self._disturbed:
            xm = self._xm
            tx += xm[0]
            ty += xm[1]
            tz += xm[2]
        dp = (self._quad_roll + tx - damp * wp + i_yz * wq * wr - wq * h_rotor) / ixx
        dq = (self._quad_pitch + m_pitch + ty - damp * wq + i_zx * wp * wr + wp * h_rotor) / iyy
        dr = (self._yaw_held + tz - damp_yaw * wr - tau_m + i_xy * wp * wq) / izz
        domega = (tau_m - rotor_drag) / self._ir  # the rotor: motor torque and air drag only
        if record:
            self._last_normal_n = normal
            self._diag = (
                rotor_lift,
                rotor_drag,
                tau_m,
                omega,
                wing_lift,
                wing_drag,
                alpha,
                1.0 if self._ff_active else 0.0,
                self._cb_yaw,
                self._cb_fwd,
                self._quad_yaw,
                normal,
                zs,
                wn,
                we,
                wd,
                self._cop_cg,
                izz * wr + self._ir * omega,
            )
        im = self._inv_m
        return (
            vx, vy, vz,
            fn * im, fe * im, fd * im,
            0.5 * (-qx * wp - qy * wq - qz * wr),
            0.5 * (qw * wp + qy * wr - qz * wq),
            0.5 * (qw * wq - qx * wr + qz * wp),
            0.5 * (qw * wr + qx * wq - qy * wp),
            dp, dq, dr,
            wrot, domega - dr,
        )  # fmt: skip

    # ------------------------------------------------------------------------------------------------
    # observation

    def truth(self, diagnostics: bool = True) -> PlantTruth:
        """The state now. ``diagnostics`` False: ``extras`` holds only ``LIGHT_DIAG_NAMES`` (the values the full
        diagnostics would give, from the step's held constants and the contact at the state), without a
        derivative evaluation: what a runner reads every tick (tests/unit/test_plant_fast_paths.py)."""
        s = self._s
        if diagnostics:
            if self._dirty:
                self._deriv(s, record=True)
                self._dirty = False
            normal = self._last_normal_n
            extras = dict(zip(_DIAG_NAMES, self._diag, strict=True))
        else:
            normal = self._last_normal_n if not self._dirty else self._contact_normal(s)
            extras = {
                "rotor_motor_torque_n_m": self._tau_eff,
                "cb_yaw_torque_n_m": self._cb_yaw,
                "quad_yaw_torque_n_m": self._quad_yaw,
                "contact_normal_n": normal,
            }
        wn, we, wd = self._wind_now
        an, ae, ad = s[3] - wn, s[4] - we, s[5] - wd
        k = self._cb_speed_k
        landed = normal > 0.0 and abs(s[5]) < 0.2
        return PlantTruth(
            t_s=self._t,
            pos_ned_m=(s[0], s[1], s[2]),
            vel_ned_m_s=(s[3], s[4], s[5]),
            q_frd_to_ned_wxyz=(s[6], s[7], s[8], s[9]),
            rates_frd_rad_s=(s[10], s[11], s[12]),
            rotor_angle_rad=s[13],
            rotor_speed_rad_s=s[14],
            rotor_accel_rad_s2=self._rotor_accel,
            cb_speed_left_rad_s=k * math.sqrt(self._cb_thrust_l),
            cb_speed_right_rad_s=k * math.sqrt(self._cb_thrust_r),
            cb_thrust_left_n=self._cb_thrust_l,
            cb_thrust_right_n=self._cb_thrust_r,
            cb_tilt_left_deg=self._cb_tilt_l,
            cb_tilt_right_deg=self._cb_tilt_r,
            cop_rail_m=self._rail,
            wing_flip_deg=self._flip,
            wing_latched=self._latched,
            quad_thrust_n=(self._quad[0], self._quad[1], self._quad[2], self._quad[3]),
            landed=landed,
            airspeed_m_s=math.sqrt(an * an + ae * ae + ad * ad),
            extras=extras,
        )

    def _contact_normal(self, s: _State) -> float:
        """The contact's normal force at ``s`` (N, 0 clear of every surface): ``_deriv``'s, the same operations."""
        cfg = self.cfg
        px, py, pz = s[0], s[1], s[2]
        zc = pz + cfg.cg_height_m
        zs = self._table_z if (px * px + py * py <= self._table_r2 and zc < self._table_z_near) else 0.0
        pen = zc - zs
        if pen > 0.0:
            normal = cfg.contact_stiffness_n_m * pen + cfg.contact_damping_n_s_m * s[5]
            if normal > 0.0:
                return normal
        return 0.0
