"""The plant as it was before the fast paths (sim/plant.py at bde69a2), kept unchanged as the oracle of
tests/unit/test_plant_fast_paths.py: the fast plant must step to the same bits. Do not edit it.

SPERO's physics for the SIL: a 6-DOF rigid body carrying a spinning (or locked) rotor, the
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
        self._last_good = PlantInputs()
        self.bad_inputs = 0  # steps whose inputs had non-finite fields (held at the last good value)
        self.last_bad_input = ""
        self._wind_base: tuple[float, float, float] = (0.0, 0.0, 0.0)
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
        self._last_normal_n = 0.0
        self._diag: tuple[float, ...] = ()
        self._update_step_constants(PlantInputs())
        self._dirty = True

    def set_fault(self, name: str, active: bool) -> None:
        if name not in PLANT_FAULTS:
            raise ValueError(f"unknown plant fault {name!r}; known: {', '.join(PLANT_FAULTS)}")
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

    def step(self, inputs: PlantInputs, dt_s: float) -> None:
        if not dt_s > 0.0:
            raise ValueError(f"Plant.step: dt_s must be positive, got {dt_s!r}")
        u = inputs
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
        k1 = d(s0)
        k2 = d(tuple([a + hh * b for a, b in zip(s0, k1, strict=True)]))  # type: ignore[arg-type]
        k3 = d(tuple([a + hh * b for a, b in zip(s0, k2, strict=True)]))  # type: ignore[arg-type]
        k4 = d(tuple([a + h * b for a, b in zip(s0, k3, strict=True)]))  # type: ignore[arg-type]
        h6 = h / 6.0
        s = [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s0, k1, k2, k3, k4, strict=True)]
        # renormalise the quaternion, wrap the rotor angle
        n = 1.0 / math.sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9])
        s[6] *= n
        s[7] *= n
        s[8] *= n
        s[9] *= n
        s[13] = _wrap_pi(s[13])
        self._rotor_accel = (s[14] - s0[14]) / h
        self._s = tuple(s)  # type: ignore[assignment]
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

    def _advance_actuators(self, u: PlantInputs, dt: float) -> None:
        p, cfg, faults = self.params, self.cfg, self._faults
        if dt != self._dt_cached:
            self._dt_cached = dt
            self._lag_a = math.exp(-dt / p.motor_time_constant_s)
        a = self._lag_a
        b = 1.0 - a
        # main rotor motor torque: bidirectional ESC, first-order lag
        tau_cmd = _clip(u.rotor_esc, -1.0, 1.0) * p.rotor_torque_limit_n_m
        self._tau_motor = a * self._tau_motor + b * tau_cmd
        # counterbalance thrusts
        cbmax = p.cb_max_thrust_n
        tl = (_clip(u.cb_throttle_left, -1.0, 1.0) + 1.0) * 0.5 * cbmax
        tr = 0.0 if "cb-esc-dead" in faults else (_clip(u.cb_throttle_right, -1.0, 1.0) + 1.0) * 0.5 * cbmax
        self._cb_thrust_l = a * self._cb_thrust_l + b * tl
        self._cb_thrust_r = a * self._cb_thrust_r + b * tr
        # quads
        qmax = p.quad_max_thrust_n
        qt = u.quad_throttle
        q = self._quad
        for i in range(4):
            q[i] = a * q[i] + b * _clip(qt[i], 0.0, 1.0) * qmax
        # servos
        if "cb-tilt-stuck" not in faults:
            step_deg = p.cb_tilt_slew_deg_s * dt
            self._cb_tilt_l = _slew(self._cb_tilt_l, _clip(u.cb_tilt_left, -1.0, 1.0) * 90.0, step_deg)
            self._cb_tilt_r = _slew(self._cb_tilt_r, _clip(u.cb_tilt_right, -1.0, 1.0) * 90.0, step_deg)
        if "cop-rail-stall" not in faults:
            target = (_clip(u.cop_rail, -1.0, 1.0) + 1.0) * 0.5 * p.rail_stroke_m
            self._rail = _slew(self._rail, target, p.cop_rail_slew_m_s * dt)
        if "flip-not-done" not in faults:
            hi = cfg.latch_fails_stop_deg if "latch-fails" in faults else cfg.flip_max_deg
            target = _clip(u.wing_flip_target_deg, cfg.flip_min_deg, hi)
            self._flip = _slew(self._flip, target, p.wing_flip_slew_deg_s * dt)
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

    def _wind(self) -> tuple[float, float, float]:
        wx, wy, wz = self._wind_base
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
        self._quad_yaw = p.quad_yaw_moment_m * (q0 + q1 - q2 - q3)
        sl, cl = math.sin(math.radians(self._cb_tilt_l)), math.cos(math.radians(self._cb_tilt_l))
        sr, cr = math.sin(math.radians(self._cb_tilt_r)), math.cos(math.radians(self._cb_tilt_r))
        self._cb_fwd = self._cb_thrust_l * cl + self._cb_thrust_r * cr
        self._cb_yaw = p.cb_arm_m * (self._cb_thrust_l * sl + self._cb_thrust_r * sr)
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
        elev = cfg.elevator_moment_n_m_per_pa * _clip(u.fw_elevator, -1.0, 1.0)
        self._elev_per_qs = elev / p.wing_area_ff_m2

    def _deriv(self, s: _State, record: bool = False) -> _State:
        px, py, pz, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr, _phi, wrot = s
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
        # ground contact at the gear, below the CG
        zc = pz + cfg.cg_height_m
        zt = -cfg.table_height_m
        tr = cfg.table_radius_m
        zs = zt if (px * px + py * py <= tr * tr and zc < zt + 0.2) else 0.0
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
        tau_m = self._tau_eff
        dp = (self._quad_roll + tx - damp * wp + (iyy - izz) * wq * wr - wq * h_rotor) / ixx
        dq = (self._quad_pitch + m_pitch + ty - damp * wq + (izz - ixx) * wp * wr + wp * h_rotor) / iyy
        dr = (self._quad_yaw + self._cb_yaw + tz - damp_yaw * wr - tau_m + (ixx - iyy) * wp * wq) / izz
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

    def truth(self) -> PlantTruth:
        if self._dirty:
            self._deriv(self._s, record=True)
            self._dirty = False
        s = self._s
        wn, we, wd = self._wind_now
        an, ae, ad = s[3] - wn, s[4] - we, s[5] - wd
        k = self._cb_speed_k
        landed = self._last_normal_n > 0.0 and abs(s[5]) < 0.2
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
            extras=dict(zip(_DIAG_NAMES, self._diag, strict=True)),
        )
