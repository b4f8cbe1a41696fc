"""A minimal quadcopter rigid body for the boards' own closed-loop tests and the real-time demo: four
first-order motors (SPEC section 1's assumptions: 10 N each, 0.25 m arm, 0.04 s, 0.016 m yaw moment per
newton, PX4 quad-x order), gravity, a flat floor at z = 0 (NED), optional external force (a push or a
pusher). It is NOT the SPERO plant (``sim/plant.py``): no main rotor, counterbalances or wing."""

from __future__ import annotations

import math

from sim.interfaces import PlantTruth
from spero_onboard.core.params import GRAVITY_M_S2, PAPER, VehicleParams


class QuadPlant:
    def __init__(self, vehicle: VehicleParams = PAPER, step_s: float = 0.002) -> None:
        self.v = vehicle
        self.step_s = step_s
        self.t_s = 0.0
        self.pos = [0.0, 0.0, 0.0]
        self.vel = [0.0, 0.0, 0.0]
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.w = [0.0, 0.0, 0.0]
        self.thrust = [0.0, 0.0, 0.0, 0.0]
        self.external_force_ned_n = (0.0, 0.0, 0.0)
        self.landed = True

    def advance(self, t_end_s: float, quad_throttle: tuple[float, float, float, float]) -> None:
        v = self.v
        d = v.quad_arm_m / math.sqrt(2.0)
        k = v.quad_yaw_moment_m
        m = v.mass_kg
        inertia = (v.i_xx_kg_m2, v.i_yy_kg_m2, v.i_body_z_kg_m2)
        tau_m = v.motor_time_constant_s
        cmd = [max(0.0, min(1.0, c)) * v.quad_max_thrust_n for c in quad_throttle]
        while self.t_s < t_end_s - 1e-12:
            h = min(self.step_s, t_end_s - self.t_s)
            f = self.thrust
            a = h / (tau_m + h)
            for i in range(4):
                f[i] += a * (cmd[i] - f[i])
            total = f[0] + f[1] + f[2] + f[3]
            tau = (-d * (f[0] - f[1] - f[2] + f[3]), d * (f[0] - f[1] + f[2] - f[3]), k * (f[0] + f[1] - f[2] - f[3]))
            w, x, y, z = self.q
            # body -z thrust in NED: third column of R times -T
            fx = -total * 2.0 * (x * z + w * y)
            fy = -total * 2.0 * (y * z - w * x)
            fz = -total * (1.0 - 2.0 * (x * x + y * y))
            ext = self.external_force_ned_n
            acc = ((fx + ext[0]) / m, (fy + ext[1]) / m, (fz + ext[2]) / m + GRAVITY_M_S2)
            on_floor = self.pos[2] >= 0.0 and acc[2] >= 0.0
            if on_floor:
                self.pos[2] = 0.0
                self.vel = [0.0, 0.0, 0.0]
                self.w = [0.0, 0.0, 0.0]
                self.landed = True
            else:
                self.landed = False
                for i in range(3):
                    self.vel[i] += acc[i] * h
                    self.pos[i] += self.vel[i] * h
                for i in range(3):
                    self.w[i] += tau[i] / inertia[i] * h
                p, qq, r = self.w
                dq = (
                    0.5 * (-x * p - y * qq - z * r),
                    0.5 * (w * p + y * r - z * qq),
                    0.5 * (w * qq - x * r + z * p),
                    0.5 * (w * r + x * qq - y * p),
                )
                nq = [self.q[i] + dq[i] * h for i in range(4)]
                n = math.sqrt(sum(c * c for c in nq))
                self.q = [c / n for c in nq]
                self.pos[2] = min(self.pos[2], 0.0)
            self.t_s += h

    def truth(self) -> PlantTruth:
        return PlantTruth(
            t_s=self.t_s,
            pos_ned_m=(self.pos[0], self.pos[1], self.pos[2]),
            vel_ned_m_s=(self.vel[0], self.vel[1], self.vel[2]),
            q_frd_to_ned_wxyz=(self.q[0], self.q[1], self.q[2], self.q[3]),
            rates_frd_rad_s=(self.w[0], self.w[1], self.w[2]),
            rotor_angle_rad=0.0,
            rotor_speed_rad_s=0.0,
            rotor_accel_rad_s2=0.0,
            cb_speed_left_rad_s=0.0,
            cb_speed_right_rad_s=0.0,
            cb_thrust_left_n=0.0,
            cb_thrust_right_n=0.0,
            cb_tilt_left_deg=0.0,
            cb_tilt_right_deg=0.0,
            cop_rail_m=0.0,
            wing_flip_deg=0.0,
            wing_latched=False,
            quad_thrust_n=(self.thrust[0], self.thrust[1], self.thrust[2], self.thrust[3]),
            landed=self.landed,
            airspeed_m_s=math.hypot(self.vel[0], self.vel[1]),
        )


def static_truth(
    t_s: float,
    pos_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    *,
    landed: bool = True,
    rotor_speed_rad_s: float = 0.0,
    cb_speeds_rad_s: tuple[float, float] = (0.0, 0.0),
    airspeed_m_s: float = 0.0,
    vel_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> PlantTruth:
    """A vehicle at rest (or moving as told): the boards' unit tests feed this."""
    return PlantTruth(
        t_s=t_s,
        pos_ned_m=pos_ned_m,
        vel_ned_m_s=vel_ned_m_s,
        q_frd_to_ned_wxyz=(1.0, 0.0, 0.0, 0.0),
        rates_frd_rad_s=(0.0, 0.0, 0.0),
        rotor_angle_rad=0.0,
        rotor_speed_rad_s=rotor_speed_rad_s,
        rotor_accel_rad_s2=0.0,
        cb_speed_left_rad_s=cb_speeds_rad_s[0],
        cb_speed_right_rad_s=cb_speeds_rad_s[1],
        cb_thrust_left_n=0.0,
        cb_thrust_right_n=0.0,
        cb_tilt_left_deg=0.0,
        cb_tilt_right_deg=0.0,
        cop_rail_m=0.0,
        wing_flip_deg=0.0,
        wing_latched=False,
        quad_thrust_n=(0.0, 0.0, 0.0, 0.0),
        landed=landed,
        airspeed_m_s=airspeed_m_s,
    )
