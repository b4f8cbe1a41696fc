"""Emulated FC2: stock PX4 standard VTOL with the four quad motors. See README.md for what is modelled.

Modes: position mode from the RC sticks (default), offboard (SET_POSITION_TARGET_LOCAL_NED after
MAV_CMD_DO_SET_MODE custom main mode 6, needs a > 2 Hz stream, falls back to position mode after
COM_OF_LOSS_T), and a failsafe descend when the local position is lost in the air.

VTOL, as stock PX4 (v1.14-v1.16) flies a standard VTOL in position mode (vtol_att_control's standard.cpp,
flight_mode_manager's FlightTaskTransition, mc_pos_control):

- TRANSITION_TO_FW: the MC position controller runs with no altitude setpoint, only a vertical velocity
  setpoint that decays to zero (time constant 2 s) from the last one, and a horizontal acceleration that
  stands for the pitch FW_PSP_OFF (0: level). The MC share (thrust and torques) is 1 up to VT_ARSP_BLEND
  and falls linearly to 0 at VT_ARSP_TRANS once VT_TRANS_MIN_TM has passed; the FW pitch control tracks
  FW_PSP_OFF x (1 - share). It completes at VT_ARSP_TRANS after VT_TRANS_MIN_TM and aborts to MC after
  VT_TRANS_TIMEOUT.
- FW: quads off; the altitude at the switch is held with a pitch setpoint (TECS in its simplest form).
- TRANSITION_TO_MC: the MC share ramps from 0 to 1 over VT_B_TRANS_RAMP (it scales the MC thrust as well
  as the torques), the FW pitch control keeps the rest; vertical as in the front transition (velocity
  only); the pitch setpoint comes from the deceleration controller (integral of VT_B_DEC_MSS minus the
  measured deceleration, gain VT_B_DEC_I, 0..0.3 rad). It ends when the forward ground speed falls below
  MPC_XY_CRUISE or after VT_B_TRANS_DUR; position mode then starts from the current velocity.

PX4 has no altitude setpoint in a transition. So that the sim can still measure how well the altitude holds,
``Fc2Setpoint.pos_ned_m`` reports the altitude at the transition's start there (the altitude the pilot held).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

from sim.interfaces import PlantTruth
from sim.plant_config import PIXHAWK_6X_IMU, ImuConfig
from sim.px4.common import (
    MAV_CMD_DO_SET_MODE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
    MAV_TYPE_VTOL_FIXEDROTOR,
    PX4_CUSTOM_MAIN_MODE_OFFBOARD,
    PX4_CUSTOM_MAIN_MODE_POSCTL,
    BatteryModel,
    Px4Board,
    TxFrame,
    mavlink,
)
from sim.px4.ekf import euler_to_quat, quat_to_euler
from sim.px4.mc_control import FLT_EPSILON, STICK_YAW_EXPO, McController, McGains, McSetpoint, expo_deadzone
from sim.px4.params import ParamStore
from spero_onboard.core.frozen import fast_init
from spero_onboard.core.params import GRAVITY_M_S2, PAPER, VehicleParams
from spero_onboard.core.states import VtolMode, VtolModes
from spero_onboard.px4.board import BoardKind

MAV_CMD_DO_VTOL_TRANSITION = 3000
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
MAV_LANDED_STATE_TAKEOFF = 3
MAV_LANDED_STATE_LANDING = 4
# FC2's own telemetry framed without message objects (common.py's TxFrame; the builders give the wire order)
_TX_EXTENDED_SYS_STATE = TxFrame(mavlink.MAVLink_extended_sys_state_message)
_TX_RC_CHANNELS = TxFrame(mavlink.MAVLink_rc_channels_message)
_TX_POSITION_TARGET_LOCAL_NED = TxFrame(mavlink.MAVLink_position_target_local_ned_message)
_TX_ATTITUDE_TARGET = TxFrame(mavlink.MAVLink_attitude_target_message)
IDLE_THROTTLE = 0.05  # armed on the ground: motors spin at idle
TAKEOFF_HEIGHT_M = 0.5  # TAKEOFF -> IN_AIR above this height over the take-off point
LAND_CONFIRM_S = 0.5  # ground contact with low thrust demand for this long -> ON_GROUND
# FW altitude hold -> pitch setpoint -> elevator (see Fc2Board._fw_pitch_control); tuned in the sim's plant
FW_ALT_P_RAD_M = 0.15  # pitch setpoint per metre below the altitude setpoint
FW_ALT_I_RAD_M_S = 0.05  # its integral (TECS' pitch integrator), limited to FW_ALT_I_MAX_RAD
FW_ALT_I_MAX_RAD = 0.15
FW_SINK_D_RAD_M_S = 0.1  # pitch setpoint per m/s of sink
FW_PITCH_MAX_RAD = 0.35
FW_PITCH_P = 4.0  # elevator per rad of pitch error at VT_ARSP_TRANS
FW_PITCH_RATE_D = 0.5  # elevator per rad/s of pitch rate at VT_ARSP_TRANS
# PX4 defaults of the VTOL parameters FC2 reads (v1.15 parameter definitions), for names the file leaves out
PX4_VTOL_DEFAULTS: dict[str, float] = {
    "VT_ARSP_BLEND": 8.0,
    "VT_ARSP_TRANS": 10.0,
    "VT_TRANS_MIN_TM": 2.0,
    "VT_TRANS_TIMEOUT": 15.0,
    "VT_B_TRANS_DUR": 10.0,  # the back transition's maximum duration
    "VT_B_TRANS_RAMP": 3.0,  # MC motors ramp up to the commanded thrust over this (capped at VT_B_TRANS_DUR)
    "VT_B_DEC_MSS": 2.0,  # deceleration the back transition's pitch controller tracks, m/s^2
    "VT_B_DEC_I": 0.1,  # its integral gain, rad per (m/s^2 s)
    "MPC_XY_CRUISE": 5.0,  # the back transition ends below this forward ground speed
    "FW_PSP_OFF": 0.0,  # pitch setpoint offset, deg: the front transition's pitch (x (1 - MC share))
}
TRANSITION_VZ_TIME_CONSTANT_S = 2.0  # FlightTaskTransition: the vertical velocity setpoint decays to 0
BACK_TRANSITION_PITCH_MAX_RAD = 0.3  # FlightTaskTransition: the deceleration integrator's limit
ACC_ESTIMATE_TIME_CONSTANT_S = 0.05  # the local position's horizontal acceleration (IMU-based in PX4)
DESCEND_NO_VZ_ACC_M_S2 = 0.15  # FlightTaskDescend without a vertical velocity estimate: this acceleration down
_MASK_POS = 0b111
_MASK_VEL = 0b111000
_MASK_ACC = 0b111000000
_MASK_YAW = 1 << 10
_MASK_YAW_RATE = 1 << 11

Vec3 = tuple[float, float, float]
_QUAD_OFF = (0.0, 0.0, 0.0, 0.0)  # the quads' throttles while the outputs are off


@fast_init
@dataclass(frozen=True, slots=True)
class Fc2Setpoint:
    """What FC2's controller is holding, in its local NED frame (the EKF's: includes any origin z offset)."""

    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    yaw_rad: float
    roll_rad: float
    pitch_rad: float
    mode: str  # "position" | "offboard" | "failsafe_descend" | "transition" | "fw" | "idle"


@fast_init
@dataclass(frozen=True, slots=True)
class Fc2Outputs:
    quad_throttle: tuple[float, float, float, float]  # PX4 quad-x order FR, RL, FL, RR, 0..1
    vtol_state: VtolMode
    fw_pitch_setpoint_rad: float  # FW altitude hold's pitch demand
    fw_elevator: float = 0.0  # FW pitch command to the elevator, -1..+1 (+ = nose up); 0 outside FW


@dataclass(frozen=True, slots=True)
class _Offboard:
    t_s: float
    type_mask: int
    pos: Vec3
    vel: Vec3
    acc: Vec3
    yaw: float
    yaw_rate: float


class Fc2Board(Px4Board):
    mav_type = MAV_TYPE_VTOL_FIXEDROTOR

    def __init__(
        self,
        *,
        port: int | None,
        params: ParamStore,
        system_id: int = 2,
        now_s: float = 0.0,
        vehicle: VehicleParams = PAPER,
        control_in_step: bool = True,
        host: str = "127.0.0.1",
        remote: tuple[str, int] | None = None,
        ekf_noise_std_m: float = 0.0,
        seed: int = 0,
        battery: BatteryModel | None = None,
        reboot_duration_s: float = 3.0,
        signing_key: bytes | None = None,
        board_kind: BoardKind = BoardKind.PIXHAWK_6X,
        sitl_airframe: int = 10043,  # a SITL's airframe (sihsim_standard_vtol)
        param_error: bool = True,
        keep_first_partner: bool = True,
        imu: ImuConfig = PIXHAWK_6X_IMU,
    ) -> None:
        super().__init__(
            system_id=system_id,
            port=port,
            params=params,
            now_s=now_s,
            host=host,
            remote=remote,
            ekf_noise_std_m=ekf_noise_std_m,
            seed=seed,
            battery=battery or BatteryModel(cells=4),
            reboot_duration_s=reboot_duration_s,
            signing_key=signing_key,
            board_kind=board_kind,
            sitl_airframe=sitl_airframe,
            param_error=param_error,
            keep_first_partner=keep_first_partner,
            imu=imu,
        )
        self.vehicle = vehicle
        self.gains = McGains.from_params(params, vehicle)
        self.controller = McController(self.gains, vehicle)
        # sticks(): (channels, params version, gains, result) of the last call
        self._sticks_for: tuple[tuple[int, ...], int, McGains, tuple[float, float, float, float]] | None = None
        self.control_in_step = control_in_step
        self._last_control_s: float | None = None
        self.airspeed_m_s = 0.0  # the airspeed sensor's last reading
        self.vtol_state = VtolModes.MC
        self._vtol_since_s = now_s
        self.landed_state = MAV_LANDED_STATE_ON_GROUND
        self._contact_since_s: float | None = None
        self._landed_since_s: float | None = now_s
        self._armed_s: float | None = None
        self._took_off = False
        self._takeoff_z = 0.0
        self.failsafe = False
        self._offboard: _Offboard | None = None
        self._pos_sp = [math.nan, math.nan, math.nan]
        self._vel_ff = [0.0, 0.0, 0.0]
        self._yaw_sp = 0.0
        self._yaw_locked = True  # StickYaw: the heading is held (False while the yaw stick's rate is non-zero)
        self._yawspeed_f = 0.0  # StickYaw's filtered yaw-rate command (rad/s)
        self._ekf_resets_seen = (0, 0, 0)  # the EKF's xy, z and heading reset counters at the last control step
        self._fw_alt_sp: float = 0.0
        self.fw_pitch_setpoint_rad = 0.0
        self.fw_elevator = 0.0
        self._fw_alt_integ_rad = 0.0
        self._trans_vz_sp = 0.0  # FlightTaskTransition's vertical velocity setpoint (NED, m/s)
        self._trans_z_ref = 0.0  # altitude at the transition's start: reported as the setpoint, not controlled
        self._decel_int_rad = 0.0  # back transition: the deceleration controller's pitch setpoint
        self._acc_xy = [0.0, 0.0]  # horizontal acceleration estimate (NED, m/s^2)
        self._acc_last_vel: Vec3 | None = None
        self._quad: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._setpoint = Fc2Setpoint((math.nan,) * 3, (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, "idle")
        self._add_stream(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0.2, self._msg_ext_sys_state)
        self._add_stream(mavlink.MAVLINK_MSG_ID_RC_CHANNELS, 0.05, self._msg_rc_channels)
        # PX4's onboard-mode defaults (mavlink_main.cpp, MAVLINK_MODE_ONBOARD): what the controller holds, 10 Hz
        self._add_stream(mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 0.1, self._msg_position_target)
        self._add_stream(mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, 0.1, self._msg_attitude_target)

    # ================================================================ public
    @property
    def setpoint(self) -> Fc2Setpoint:
        return self._setpoint

    def _outputs_off(self) -> bool:
        """Disarmed, killed, rebooting or terminated: the outputs are off at once, not at the next step."""
        return not self.armed or self.kill_engaged or self.rebooting or self.terminated

    def outputs(self) -> Fc2Outputs:
        if self._outputs_off():
            return Fc2Outputs(_QUAD_OFF, self.vtol_state, 0.0)
        return Fc2Outputs(self._quad, self.vtol_state, self.fw_pitch_setpoint_rad, self.fw_elevator)

    def quad_throttle(self) -> tuple[float, float, float, float]:
        """``outputs().quad_throttle`` without building the ``Fc2Outputs`` (the record reads it every tick);
        tests/unit/test_px4_board_cached.py checks it against ``outputs()``."""
        return _QUAD_OFF if self._outputs_off() else self._quad

    def landed(self) -> bool:
        return self.landed_state == MAV_LANDED_STATE_ON_GROUND

    @property
    def offboard(self) -> bool:
        return self.custom_main_mode == PX4_CUSTOM_MAIN_MODE_OFFBOARD

    def sticks(self) -> tuple[float, float, float, float]:
        """(pitch fwd+, roll right+, throttle up+, yaw right+), each -1..1 with PX4's dead zone applied;
        channels from RC_MAP_PITCH/ROLL/THROTTLE/YAW (fallback 2/1/3/4), 1000..2000 us, centre 1500."""
        rc, version, gains = self.rc_channels_us, self.params.version, self.gains
        last = self._sticks_for
        if last is not None and last[0] is rc and last[1] == version and last[2] is gains:
            return last[3]  # the channels, the parameters and the gains it was computed from: unchanged
        out: list[float] = []
        for name, fallback in (("RC_MAP_PITCH", 2), ("RC_MAP_ROLL", 1), ("RC_MAP_THROTTLE", 3), ("RC_MAP_YAW", 4)):
            ch = int(self.params.get(name, fallback)) or fallback
            raw = rc[ch - 1] if 0 < ch <= len(rc) else 1500
            v = max(-1.0, min(1.0, (raw - 1500) / 500.0))
            if name == "RC_MAP_YAW":  # PX4 main: Sticks::getYawExpo(), expo_deadzone(yaw, 0.6, MAN_DEADZONE)
                v = expo_deadzone(v, STICK_YAW_EXPO, self.gains.yaw_deadzone)
            else:
                dz = self.gains.hold_dz
                v = 0.0 if abs(v) < dz else math.copysign((abs(v) - dz) / (1.0 - dz), v)
            out.append(v)
        result = (out[0], out[1], out[2], out[3])
        self._sticks_for = (rc, version, gains, result)
        return result

    def control_step(self, now_s: float, dt_s: float, truth: PlantTruth) -> None:
        """One controller update (100-500 Hz; tuned and tested at 100 Hz). Everything it acts on is the board's
        own: the EKF's position, velocity and attitude, the bias-corrected gyro (``self.ekf``), and the airspeed
        sensor (the only thing read from ``truth``, see ``_sense_airspeed``)."""
        self.airspeed_m_s = self._sense_airspeed(truth)
        self._last_control_s = now_s
        self._on_ekf_resets()
        dt_s = max(0.0, min(dt_s, 0.05))
        if not self.armed or self.kill_engaged or self.rebooting or self.terminated:
            self._quad = (0.0, 0.0, 0.0, 0.0)
            self.controller.reset()
            self._hold_here()
            self._setpoint = self._make_sp("idle")
            return
        if self.landed_state == MAV_LANDED_STATE_ON_GROUND:
            self._quad = (IDLE_THROTTLE,) * 4
            self.controller.reset()
            self._hold_here()
            if self.sticks()[2] > 0.0 and self.ekf.navigating:
                self.landed_state = MAV_LANDED_STATE_TAKEOFF
                self._took_off = True
                self._takeoff_z = self.ekf.pos_ned_m[2]
                self._landed_since_s = None
            else:
                self._setpoint = self._make_sp("idle")
                return
        ekf = self.ekf
        self._update_acc_estimate(dt_s)
        if self.vtol_state == VtolModes.FW:
            self._quad = (0.0, 0.0, 0.0, 0.0)
            self.controller.reset_rate_loop()
            self._fw_pitch_control(dt_s)
            self._setpoint = Fc2Setpoint(
                (math.nan, math.nan, self._fw_alt_sp),
                ekf.vel_ned_m_s,
                self._yaw_sp,
                0.0,
                self.fw_pitch_setpoint_rad,
                "fw",
            )
            return
        sp, mode = self._mc_setpoint(now_s, dt_s)
        out = self.controller.update(
            dt_s, sp, pos=ekf.pos_ned_m, vel=ekf.vel_ned_m_s, q=ekf.q_wxyz, rates=ekf.rates_frd_rad_s
        )
        self._quad = out.quad_throttle
        r, p, _ = quat_to_euler(out.q_sp)
        if mode == "transition":
            # PX4's transition blend: the quads (thrust and torques) x w, the FW torques x (1 - w), both
            # attitude controllers tracking the same attitude setpoint
            w = self._mc_weight(now_s)
            self._quad = (w * self._quad[0], w * self._quad[1], w * self._quad[2], w * self._quad[3])
            if self.vtol_state == VtolModes.TRANSITION_TO_FW:
                p = math.radians(self._p("FW_PSP_OFF")) * (1.0 - w)
            self.fw_pitch_setpoint_rad = p
            self.fw_elevator = (1.0 - w) * self._fw_elevator_for(p)
            self._fw_alt_integ_rad = 0.0
            pos_report: Vec3 = (math.nan, math.nan, self._trans_z_ref)
        else:
            self.fw_elevator = 0.0
            self._fw_alt_integ_rad = 0.0
            pos_report = sp.pos_ned_m
        self._setpoint = Fc2Setpoint(pos_report, sp.vel_ff_ned_m_s, sp.yaw_rad, r, p, mode)
        self._land_detect(now_s, out.thrust_norm, sp.vel_ff_ned_m_s[2])

    # ================================================================ internals
    def _p(self, name: str) -> float:
        return self.params.get(name, PX4_VTOL_DEFAULTS[name])

    def _sense_airspeed(self, truth: PlantTruth) -> float:
        """FC2's airspeed sensor (a standard VTOL's differential-pressure sensor, which VT_ARSP_BLEND /
        VT_ARSP_TRANS act on): the plant's airspeed, without sensor error (a limit, sim/px4/README.md)."""
        return truth.airspeed_m_s

    def _yaw_est(self) -> float:
        return self.ekf.euler_rad()[2]

    def _mc_weight(self, now_s: float) -> float:
        """PX4 standard VTOL's MC share (its mc weight: MC thrust and torques x w, FW torques x (1 - w)).

        TRANSITION_TO_FW: 1 below VT_ARSP_BLEND or before VT_TRANS_MIN_TM, then falling linearly to 0 at
        VT_ARSP_TRANS. TRANSITION_TO_MC: rising linearly from 0 to 1 over VT_B_TRANS_RAMP (PX4 caps the ramp at
        VT_B_TRANS_DUR; 0 = full share at once). 1 in MC, 0 in FW."""
        since = now_s - self._vtol_since_s
        if self.vtol_state == VtolModes.TRANSITION_TO_MC:
            ramp = min(self._p("VT_B_TRANS_RAMP"), self._p("VT_B_TRANS_DUR"))
            return 1.0 if ramp <= 0.0 else max(0.0, min(1.0, since / ramp))
        if self.vtol_state == VtolModes.FW:
            return 0.0
        if self.vtol_state != VtolModes.TRANSITION_TO_FW:
            return 1.0
        blend, trans = self._p("VT_ARSP_BLEND"), self._p("VT_ARSP_TRANS")
        airspeed = self.airspeed_m_s
        if not 0.0 < blend < trans or since < self._p("VT_TRANS_MIN_TM") or airspeed < blend:
            return 1.0
        return max(0.0, min(1.0, (trans - airspeed) / (trans - blend)))

    def _update_acc_estimate(self, dt_s: float) -> None:
        """Horizontal acceleration (PX4's local position ax, ay), low-passed from the estimated velocity."""
        v = self.ekf.vel_ned_m_s
        last = self._acc_last_vel
        self._acc_last_vel = v
        if last is None or dt_s <= 0.0:
            return
        a = dt_s / (ACC_ESTIMATE_TIME_CONSTANT_S + dt_s)
        for i in range(2):
            self._acc_xy[i] += a * ((v[i] - last[i]) / dt_s - self._acc_xy[i])

    def _back_transition_pitch(self, dt_s: float) -> float:
        """FlightTaskTransition's back-transition pitch setpoint (position mode: no target point, so the
        deceleration setpoint is VT_B_DEC_MSS): the integral of VT_B_DEC_I x (setpoint - measured
        deceleration along the ground track), limited to 0..0.3 rad."""
        vx, vy, _ = self.ekf.vel_ned_m_s
        speed = math.hypot(vx, vy)
        ux, uy = (vx / speed, vy / speed) if speed > 1e-6 else (0.0, 0.0)
        decel = -(self._acc_xy[0] * ux + self._acc_xy[1] * uy)
        err = self._p("VT_B_DEC_MSS") - decel
        self._decel_int_rad += self._p("VT_B_DEC_I") * err * dt_s
        self._decel_int_rad = max(0.0, min(BACK_TRANSITION_PITCH_MAX_RAD, self._decel_int_rad))
        return self._decel_int_rad

    def _start_transition(self, state: VtolMode, now_s: float, vz_sp_ned_m_s: float) -> None:
        self._set_vtol(state, now_s)
        self._trans_vz_sp = vz_sp_ned_m_s
        self._trans_z_ref = self.ekf.pos_ned_m[2]
        self._decel_int_rad = 0.0

    def _enter_mc_from_transition(self) -> None:
        """MC after a transition: position mode's task starts from the current state, the velocity setpoint
        from the current horizontal velocity and the transition's vertical one (PX4's flight tasks activate
        from the last setpoint, NaN parts from the estimate), then ramps to the sticks at MPC_ACC_HOR."""
        self._hold_here()
        v = self.ekf.vel_ned_m_s
        self._vel_ff = [v[0], v[1], self._trans_vz_sp]
        self._report_setpoint((self._pos_sp[0], self._pos_sp[1], self._pos_sp[2]), "position")

    def _report_setpoint(self, pos_ned_m: Vec3, mode: str) -> None:
        """The setpoint of a mode entered after this tick's control update, reported from this tick on (the
        controller flies it from the next update)."""
        self._setpoint = dataclasses.replace(self._setpoint, pos_ned_m=pos_ned_m, mode=mode)

    def _fw_elevator_for(self, pitch_sp_rad: float) -> float:
        _, pitch, _ = self.ekf.euler_rad()
        return fw_elevator_law(
            pitch_sp_rad,
            pitch_rad=pitch,
            pitch_rate_rad_s=self.ekf.rates_frd_rad_s[1],
            airspeed_m_s=self.airspeed_m_s,
            trim_airspeed_m_s=self._p("VT_ARSP_TRANS"),
        )

    def _fw_pitch_control(self, dt_s: float) -> None:
        """FW altitude hold, TECS in its simplest form: altitude error (PI) and sink rate -> pitch setpoint ->
        a PD on pitch and pitch rate -> the elevator, scaled by (VT_ARSP_TRANS / airspeed)^2 as the elevator's
        authority grows with dynamic pressure (PX4's airspeed scaling). The pusher is the daemon's."""
        ekf = self.ekf
        _, pitch, _ = ekf.euler_rad()
        self.fw_pitch_setpoint_rad, self.fw_elevator, self._fw_alt_integ_rad = fw_pitch_law(
            dt_s,
            z_ned_m=ekf.pos_ned_m[2],
            z_sp_ned_m=self._fw_alt_sp,
            vz_ned_m_s=ekf.vel_ned_m_s[2],
            pitch_rad=pitch,
            pitch_rate_rad_s=ekf.rates_frd_rad_s[1],
            airspeed_m_s=self.airspeed_m_s,
            trim_airspeed_m_s=self._p("VT_ARSP_TRANS"),
            integ_rad=self._fw_alt_integ_rad,
        )

    def _make_sp(self, mode: str) -> Fc2Setpoint:
        return Fc2Setpoint(
            (self._pos_sp[0], self._pos_sp[1], self._pos_sp[2]), (0.0, 0.0, 0.0), self._yaw_sp, 0.0, 0.0, mode
        )

    def _hold_here(self) -> None:
        p = self.ekf.pos_ned_m
        self._pos_sp = [p[0], p[1], p[2]]
        self._vel_ff = [0.0, 0.0, 0.0]
        self._yaw_sp = self._yaw_est()
        self._yaw_locked = True
        self._yawspeed_f = 0.0

    def _mc_setpoint(self, now_s: float, dt_s: float) -> tuple[McSetpoint, str]:
        g = self.gains
        if not self.ekf.navigating:
            if not self.failsafe:
                self.failsafe = True
                self._say(MAV_SEVERITY_CRITICAL, "Failsafe: no local position, descending")
            self.landed_state = MAV_LANDED_STATE_LANDING
        if self.failsafe:
            return self._descend_setpoint(), "failsafe_descend"
        transitioning = self.vtol_state in (VtolModes.TRANSITION_TO_FW, VtolModes.TRANSITION_TO_MC)
        if self.offboard and self._offboard is not None and not transitioning:
            return self._offboard_setpoint(), "offboard"
        # position mode: sticks -> smoothed velocity -> integrated position setpoint (PX4's smooth-vel task)
        sx, sy, sz, syaw = self.sticks()
        yaw = self._yaw_est()
        c, s = math.cos(yaw), math.sin(yaw)
        vmax = g.vel_manual_m_s
        target = [
            (c * sx - s * sy) * vmax,
            (s * sx + c * sy) * vmax,
            -sz * g.vel_max_up_m_s if sz > 0.0 else -sz * g.vel_max_dn_m_s,
        ]
        if transitioning:
            return self._transition_setpoint(dt_s), "transition"
        acc = [0.0, 0.0, 0.0]
        for i in range(3):
            lim = g.acc_hor_m_s2 if i < 2 else (g.acc_up_m_s2 if target[2] < self._vel_ff[2] else g.acc_down_m_s2)
            dv = max(-lim * dt_s, min(lim * dt_s, target[i] - self._vel_ff[i]))
            self._vel_ff[i] += dv
            acc[i] = dv / dt_s if dt_s > 0.0 else 0.0
            if not math.isfinite(self._pos_sp[i]):
                self._pos_sp[i] = self.ekf.pos_ned_m[i]
            self._pos_sp[i] += self._vel_ff[i] * dt_s
        yawspeed = self._stick_yaw(syaw, yaw, dt_s)
        return (
            McSetpoint(
                (self._pos_sp[0], self._pos_sp[1], self._pos_sp[2]),
                (self._vel_ff[0], self._vel_ff[1], self._vel_ff[2]),
                (acc[0], acc[1], acc[2]),
                self._yaw_sp,
                yawspeed,
            ),
            "position",
        )

    def _on_ekf_resets(self) -> None:
        """PX4's flight tasks on an estimator reset (FlightTask::_checkEkfResetCounters, the smooth-velocity
        task's handlers): a position reset puts the position setpoint where the estimate now is
        (setCurrentPosition), so the vehicle does not fly the reset's step; a heading reset turns the yaw
        setpoint with it (FlightTaskManualAltitude::_ekfResetHandlerHeading)."""
        ekf = self.ekf
        seen = (ekf.xy_reset_counter, ekf.z_reset_counter, ekf.heading_reset_counter)
        if seen == self._ekf_resets_seen:
            return
        xy, z, heading = self._ekf_resets_seen
        p = ekf.pos_ned_m
        if seen[0] != xy and math.isfinite(self._pos_sp[0]):
            self._pos_sp[0], self._pos_sp[1] = p[0], p[1]
        if seen[1] != z and math.isfinite(self._pos_sp[2]):
            self._pos_sp[2] = p[2]
        if seen[2] != heading:
            self._yaw_sp = _wrap(self._yaw_sp + ekf.delta_heading)
        self._ekf_resets_seen = seen

    def _stick_yaw(self, stick: float, yaw: float, dt_s: float) -> float:
        """PX4's StickYaw::generateYawSetpoint and PositionControl's NaN yaw: the stick's rate (MPC_MAN_Y_MAX)
        through a first-order filter (MPC_MAN_Y_TAU); while that rate is above FLT_EPSILON the heading is free
        (the setpoint follows the estimate, the rate is fed forward); once it has decayed, the heading locks to
        the estimate of that moment and is held. Returns the yaw-rate feedforward."""
        g = self.gains
        alpha = dt_s / (g.yaw_tau_s + dt_s) if g.yaw_tau_s + dt_s > FLT_EPSILON else 1.0
        rate = self._yawspeed_f + alpha * (stick * g.man_yaw_max_rad_s - self._yawspeed_f)
        self._yawspeed_f = rate
        rotating = abs(rate) > FLT_EPSILON
        if rotating or not self._yaw_locked:
            self._yaw_sp = yaw
        self._yaw_locked = not rotating
        return rate

    def _descend_setpoint(self) -> McSetpoint:
        """PX4's FlightTaskDescend: level, to minimise drift; down at MPC_LAND_SPEED while the vertical velocity
        estimate is valid, else at a constant thrust for 0.15 m/s^2 downwards (a crash landing: PX4's land
        detector then sees neither low thrust nor a commanded descent, so it never declares the landing)."""
        nan = math.nan
        if self.ekf.status().v_z_valid:
            vel = (0.0, 0.0, self.gains.land_speed_m_s)
            return McSetpoint((nan, nan, nan), vel, yaw_rad=self._yaw_sp, level_xy=True)
        acc = (0.0, 0.0, DESCEND_NO_VZ_ACC_M_S2)
        return McSetpoint((nan, nan, nan), (0.0, 0.0, nan), acc, self._yaw_sp, level_xy=True, accel_z=True)

    def _transition_setpoint(self, dt_s: float) -> McSetpoint:
        """PX4's FlightTaskTransition (both directions; the sticks are not read): no position setpoint; the
        vertical velocity setpoint decays to 0 with a 2 s time constant; horizontally only an acceleration,
        the one that tilts the thrust by the pitch setpoint (FW_PSP_OFF forwards, the deceleration
        controller backwards) along the heading."""
        a = dt_s / (TRANSITION_VZ_TIME_CONSTANT_S + dt_s)
        self._trans_vz_sp += a * (0.0 - self._trans_vz_sp)
        if self.vtol_state == VtolModes.TRANSITION_TO_MC:
            pitch_sp = self._back_transition_pitch(dt_s)
        else:
            pitch_sp = math.radians(self._p("FW_PSP_OFF"))
        heading = self._yaw_est()
        acc = -math.tan(pitch_sp) * GRAVITY_M_S2  # along the heading: nose up = decelerate
        p = self.ekf.pos_ned_m
        self._pos_sp = [p[0], p[1], p[2]]
        return McSetpoint(
            (math.nan, math.nan, math.nan),
            (0.0, 0.0, self._trans_vz_sp),
            (acc * math.cos(heading), acc * math.sin(heading), 0.0),
            yaw_rad=self._yaw_sp,
            level_xy=True,
        )

    def _offboard_setpoint(self) -> McSetpoint:
        o = self._offboard
        assert o is not None
        m = o.type_mask
        p = self.ekf.pos_ned_m
        pos = (math.nan, math.nan, math.nan) if m & _MASK_POS else o.pos
        vel = (0.0, 0.0, 0.0) if m & _MASK_VEL else o.vel
        acc = (0.0, 0.0, 0.0) if m & _MASK_ACC else o.acc
        if m & _MASK_YAW or not math.isfinite(o.yaw):
            yaw = self._yaw_sp
        else:
            yaw = o.yaw
        yaw_rate = 0.0 if (m & _MASK_YAW_RATE or not math.isfinite(o.yaw_rate)) else o.yaw_rate
        self._yaw_sp = yaw
        self._pos_sp = [pos[i] if math.isfinite(pos[i]) else p[i] for i in range(3)]
        self._vel_ff = [0.0, 0.0, 0.0]
        return McSetpoint(pos, vel, acc, yaw, yaw_rate)

    def _ground_contact(self, thrust_norm: float, vz_sp_ned_m_s: float) -> bool:
        """PX4's MulticopterLandDetector ground contact, on the estimate: low thrust (below MPC_THR_MIN + 0.3 x
        (hover - min)) or a commanded descent (>= 1.1 LNDMC_Z_VEL_MAX) that does not move ("hit ground"), and
        neither vertical (LNDMC_Z_VEL_MAX) nor horizontal (LNDMC_XY_VEL_MAX) movement."""
        v = self.ekf.vel_ned_m_s
        g = self.gains
        z_max, xy_max, _trig_s = self._lndmc_params()
        vertical = abs(v[2]) > z_max
        horizontal = math.hypot(v[0], v[1]) > xy_max
        low_thrust = thrust_norm <= g.thr_min + (g.hover_thrust - g.thr_min) * 0.3
        hit_ground = vz_sp_ned_m_s >= 1.1 * z_max and not vertical
        return (low_thrust or hit_ground) and not horizontal and not vertical

    def _land_detect(self, now_s: float, thrust_norm: float, vz_sp_ned_m_s: float) -> None:
        height = self._takeoff_z - self.ekf.pos_ned_m[2]
        if self.landed_state == MAV_LANDED_STATE_TAKEOFF and height > TAKEOFF_HEIGHT_M:
            self.landed_state = MAV_LANDED_STATE_IN_AIR
        descending = self._vel_ff[2] > 0.1 or self.failsafe
        if self.landed_state == MAV_LANDED_STATE_IN_AIR and descending and height < TAKEOFF_HEIGHT_M:
            self.landed_state = MAV_LANDED_STATE_LANDING
        if self.landed_state == MAV_LANDED_STATE_LANDING and not descending and height > TAKEOFF_HEIGHT_M:
            self.landed_state = MAV_LANDED_STATE_IN_AIR
        if self._ground_contact(thrust_norm, vz_sp_ned_m_s) and self.landed_state != MAV_LANDED_STATE_TAKEOFF:
            if self._contact_since_s is None:
                self._contact_since_s = now_s
            elif now_s - self._contact_since_s >= LAND_CONFIRM_S:
                self.landed_state = MAV_LANDED_STATE_ON_GROUND
                self._landed_since_s = now_s
                self._quad = (IDLE_THROTTLE,) * 4
                self._say(MAV_SEVERITY_INFO, "Landing detected")
        else:
            self._contact_since_s = None

    # ================================================================ board hooks
    def _step_board(self, now_s: float, truth: PlantTruth) -> None:
        self.airspeed_m_s = self._sense_airspeed(truth)
        if self.control_in_step:
            last = self._last_control_s
            self.control_step(now_s, 0.01 if last is None else now_s - last, truth)
        if not self.armed:
            self.landed_state = MAV_LANDED_STATE_ON_GROUND  # PX4: "When not armed, consider to be landed"
            self.failsafe = False
            self._took_off = False
        elif self.landed_state == MAV_LANDED_STATE_ON_GROUND:
            if self._landed_since_s is None:
                self._landed_since_s = now_s
            if self._took_off:
                if now_s - self._landed_since_s >= self.params.get("COM_DISARM_LAND", 2.0) > 0.0:
                    self._disarm_now("Disarmed: landed")
            elif self._armed_s is not None:
                pre = self.params.get("COM_DISARM_PRFLT", 10.0)
                if pre > 0.0 and now_s - self._armed_s >= pre:
                    self._disarm_now("Disarmed: no takeoff")
        self._step_vtol(now_s)
        self._step_offboard(now_s)

    def _step_vtol(self, now_s: float) -> None:
        since = now_s - self._vtol_since_s
        if self.vtol_state == VtolModes.TRANSITION_TO_FW:
            if self.airspeed_m_s >= self._p("VT_ARSP_TRANS") and since >= self._p("VT_TRANS_MIN_TM"):
                self._set_vtol(VtolModes.FW, now_s)
                self._fw_alt_sp = self.ekf.pos_ned_m[2]
                self._report_setpoint((math.nan, math.nan, self._fw_alt_sp), "fw")
                self._say(MAV_SEVERITY_INFO, "Transition to fixed-wing complete")
            elif since >= self._p("VT_TRANS_TIMEOUT"):
                self._set_vtol(VtolModes.MC, now_s)
                self._enter_mc_from_transition()
                self._say(MAV_SEVERITY_CRITICAL, "Transition timeout: aborted to MC")
        elif self.vtol_state == VtolModes.TRANSITION_TO_MC and (
            # PX4: over when the ground speed along the body's x axis falls below MPC_XY_CRUISE, or after
            # VT_B_TRANS_DUR
            _body_x_speed(self.ekf.q_wxyz, self.ekf.vel_ned_m_s) < self._p("MPC_XY_CRUISE")
            or since >= self._p("VT_B_TRANS_DUR")
        ):
            self._set_vtol(VtolModes.MC, now_s)
            self._enter_mc_from_transition()
            self._say(MAV_SEVERITY_INFO, "Transition to multicopter complete")
        # PX4 keeps the VTOL state through disarm (no reset in vtol_att_control): FW on the ground stays FW

    def _on_ground_for_vtol(self) -> bool:
        """VtolType::can_transition_on_ground(): ``!armed || landed``."""
        return not self.armed or self.landed()

    def _set_vtol(self, state: VtolMode, now_s: float) -> None:
        self.vtol_state = state
        self._vtol_since_s = now_s

    def _step_offboard(self, now_s: float) -> None:
        if self.offboard:
            o = self._offboard
            if o is None or now_s - o.t_s > self.params.get("COM_OF_LOSS_T", 1.0):
                self.custom_main_mode = PX4_CUSTOM_MAIN_MODE_POSCTL
                self._say(MAV_SEVERITY_WARNING, "Offboard lost: position mode")
                self._hold_here()

    def _on_armed(self, now_s: float) -> None:
        self._armed_s = now_s
        self._took_off = False
        self.failsafe = False
        self.landed_state = MAV_LANDED_STATE_ON_GROUND
        self._landed_since_s = now_s

    def _arming_checks(self) -> str | None:
        if not self.landed():
            return "Arming denied: vehicle not landed"
        return super()._arming_checks()

    def _on_reboot(self) -> None:
        self.vtol_state = VtolModes.MC
        self.custom_main_mode = PX4_CUSTOM_MAIN_MODE_POSCTL
        self._offboard = None
        self._quad = (0.0, 0.0, 0.0, 0.0)
        self.controller.reset()

    def _load(self) -> float:
        return sum(self._quad) / 4.0

    def _handle_board_message(self, msg: mavlink.MAVLink_message, now_s: float) -> bool:
        if msg.get_msgId() != mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            return False
        if not self._for_us(msg.target_system) or msg.coordinate_frame != 1:
            return True
        self._offboard = _Offboard(
            now_s,
            msg.type_mask,
            (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz),
            msg.yaw,
            msg.yaw_rate,
        )
        return True

    def _handle_board_command(self, msg: mavlink.MAVLink_command_long_message, now_s: float) -> int | None:
        if msg.command == MAV_CMD_DO_VTOL_TRANSITION:
            return self._on_vtol_request(round(msg.param1), now_s)
        if msg.command == MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MAV_RESULT_UNSUPPORTED
            main = round(msg.param2)
            if main == PX4_CUSTOM_MAIN_MODE_OFFBOARD:
                o = self._offboard
                if o is None or now_s - o.t_s > 0.5:  # PX4 wants a > 2 Hz setpoint stream first
                    self._say(MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
                    return MAV_RESULT_TEMPORARILY_REJECTED
                self.custom_main_mode = main
                return MAV_RESULT_ACCEPTED
            if main == PX4_CUSTOM_MAIN_MODE_POSCTL:
                self.custom_main_mode = main
                self._hold_here()
                return MAV_RESULT_ACCEPTED
            return MAV_RESULT_UNSUPPORTED
        return None

    def _on_vtol_request(self, target: int, now_s: float) -> int:
        if target == int(VtolModes.FW):
            if self.vtol_state in (VtolModes.FW, VtolModes.TRANSITION_TO_FW):
                return MAV_RESULT_ACCEPTED
            if self._on_ground_for_vtol():
                # PX4 (vtol_att_control): accepted, and VtolType::can_transition_on_ground() (disarmed or landed)
                # completes the front transition at once: FW on the ground, quads off
                self._set_vtol(VtolModes.FW, now_s)
                return MAV_RESULT_ACCEPTED
            self._start_transition(VtolModes.TRANSITION_TO_FW, now_s, self._vel_ff[2])
            return MAV_RESULT_ACCEPTED
        if target == int(VtolModes.MC):
            if self.vtol_state in (VtolModes.MC, VtolModes.TRANSITION_TO_MC):
                return MAV_RESULT_ACCEPTED
            if self._on_ground_for_vtol():  # can_transition_on_ground(): straight back to MC
                self._set_vtol(VtolModes.MC, now_s)
                return MAV_RESULT_ACCEPTED
            if self.vtol_state == VtolModes.TRANSITION_TO_FW:  # abort: straight back to MC, as PX4 does
                self._set_vtol(VtolModes.MC, now_s)
                self._enter_mc_from_transition()
                return MAV_RESULT_ACCEPTED
            vz = self.ekf.vel_ned_m_s[2]  # no MC setpoint in FW: from the estimate
            self._start_transition(VtolModes.TRANSITION_TO_MC, now_s, vz)
            return MAV_RESULT_ACCEPTED
        return MAV_RESULT_DENIED

    # ================================================================ streams
    def _msg_ext_sys_state(self, now_s: float) -> mavlink.MAVLink_message | bytes:
        if self._fast_tx:
            return _TX_EXTENDED_SYS_STATE.frame(self._mav, int(self.vtol_state), self.landed_state)
        return mavlink.MAVLink_extended_sys_state_message(int(self.vtol_state), self.landed_state)

    def _controlling(self) -> bool:
        """PX4 publishes its setpoints (and so streams them) only while a controller runs: armed, not idle."""
        return self.armed and not self.rebooting and self._setpoint.mode != "idle"

    def _msg_position_target(self, now_s: float) -> mavlink.MAVLink_message | bytes | None:
        """POSITION_TARGET_LOCAL_NED as PX4 streams vehicle_local_position_setpoint: NaN parts sent as NaN with
        their IGNORE bits set (x/y in a transition or FW, where PX4 controls no horizontal position)."""
        if not self._controlling():
            return None
        sp = self._setpoint
        pos = sp.pos_ned_m
        mask = 0
        for bit, v in ((1, pos[0]), (2, pos[1]), (4, pos[2])):
            if not math.isfinite(v):
                mask |= bit
        mask |= 0x1C0 | 0x800  # no acceleration, no yaw rate in the setpoint
        vel = sp.vel_ned_m_s
        if self._fast_tx:  # wire order: time, x y z, vx vy vz, afx afy afz, yaw, yaw rate, type_mask, frame
            return _TX_POSITION_TARGET_LOCAL_NED.frame(
                self._mav, self.time_boot_ms(now_s), pos[0], pos[1], pos[2], vel[0], vel[1], vel[2], 0.0, 0.0, 0.0,
                sp.yaw_rad, 0.0, mask, 1,
            )  # fmt: skip
        return mavlink.MAVLink_position_target_local_ned_message(
            self.time_boot_ms(now_s), 1, mask, pos[0], pos[1], pos[2], vel[0], vel[1], vel[2], 0.0, 0.0, 0.0,
            sp.yaw_rad, 0.0,
        )  # fmt: skip

    def _msg_attitude_target(self, now_s: float) -> mavlink.MAVLink_message | bytes | None:
        """ATTITUDE_TARGET: the attitude the controller holds (vehicle_attitude_setpoint), body rates ignored."""
        if not self._controlling():
            return None
        sp = self._setpoint
        q = euler_to_quat(sp.roll_rad, sp.pitch_rad, sp.yaw_rad)
        thrust = sum(self._quad) / 4.0
        if self._fast_tx:  # wire order: time, q[4], body rates, thrust, type_mask
            return _TX_ATTITUDE_TARGET.frame(
                self._mav, self.time_boot_ms(now_s), q[0], q[1], q[2], q[3], 0.0, 0.0, 0.0, thrust, 0x07
            )
        return mavlink.MAVLink_attitude_target_message(self.time_boot_ms(now_s), 0x07, list(q), 0.0, 0.0, 0.0, thrust)

    def _msg_rc_channels(self, now_s: float) -> mavlink.MAVLink_message | bytes | None:
        rc = self.rc_channels_us
        if not rc:
            return None  # PX4 sends RC_CHANNELS only with a receiver signal
        ch = list(rc[:18]) + [65535] * (18 - min(18, len(rc)))
        if self._fast_tx:  # wire order: time, chan1..18, chancount, rssi
            return _TX_RC_CHANNELS.frame(self._mav, self.time_boot_ms(now_s), *ch, min(18, len(rc)), 255)
        return mavlink.MAVLink_rc_channels_message(self.time_boot_ms(now_s), min(18, len(rc)), *ch, 255)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _body_x_speed(q: tuple[float, float, float, float], v: Vec3) -> float:
    """The velocity ``v`` (NED)'s component along the body's x (forward) axis of attitude ``q``, m/s."""
    w, x, y, z = q
    bx = (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y))  # body x in NED
    return bx[0] * v[0] + bx[1] * v[1] + bx[2] * v[2]


def quad_throttles(values: Sequence[float]) -> tuple[float, float, float, float]:
    return (float(values[0]), float(values[1]), float(values[2]), float(values[3]))


def fw_pitch_law(
    dt_s: float,
    *,
    z_ned_m: float,
    z_sp_ned_m: float,
    vz_ned_m_s: float,
    pitch_rad: float,
    pitch_rate_rad_s: float,
    airspeed_m_s: float,
    trim_airspeed_m_s: float,
    integ_rad: float,
) -> tuple[float, float, float]:
    """One step of FC2's FW altitude hold: (pitch setpoint rad, elevator -1..+1, new altitude integral rad).

    Altitude error (P + I) and sink rate -> pitch setpoint (limited to FW_PITCH_MAX_RAD); a PD on pitch and
    pitch rate -> the elevator, scaled by (trim / airspeed)^2 (limited to 4x) since the elevator's authority
    grows with dynamic pressure."""
    err = z_ned_m - z_sp_ned_m  # NED: > 0 = below the setpoint
    integ = max(-FW_ALT_I_MAX_RAD, min(FW_ALT_I_MAX_RAD, integ_rad + FW_ALT_I_RAD_M_S * err * dt_s))
    raw = FW_ALT_P_RAD_M * err + FW_SINK_D_RAD_M_S * vz_ned_m_s + integ
    pitch_sp = max(-FW_PITCH_MAX_RAD, min(FW_PITCH_MAX_RAD, raw))
    cmd = fw_elevator_law(
        pitch_sp,
        pitch_rad=pitch_rad,
        pitch_rate_rad_s=pitch_rate_rad_s,
        airspeed_m_s=airspeed_m_s,
        trim_airspeed_m_s=trim_airspeed_m_s,
    )
    return pitch_sp, cmd, integ


def fw_elevator_law(
    pitch_sp_rad: float, *, pitch_rad: float, pitch_rate_rad_s: float, airspeed_m_s: float, trim_airspeed_m_s: float
) -> float:
    """FC2's FW pitch attitude control: a PD on pitch and pitch rate -> the elevator (-1..+1), scaled by
    (trim / airspeed)^2 (limited to 4x) since the elevator's authority grows with dynamic pressure."""
    scale = min(4.0, (trim_airspeed_m_s / max(airspeed_m_s, 0.5 * trim_airspeed_m_s)) ** 2)
    cmd = scale * (FW_PITCH_P * (pitch_sp_rad - pitch_rad) - FW_PITCH_RATE_D * pitch_rate_rad_s)
    return max(-1.0, min(1.0, cmd))
