"""Emulated FC1, the stop-rotor board: PX4 with six "Peripheral via Actuator Set 1..6" outputs driven by
MAV_CMD_DO_SET_ACTUATOR, the bidirectional main rotor ESC, and RAW_RPM for the rotor and counterbalances.

Output rule (PX4's, SPEC section 3):
- DO_SET_ACTUATOR (COMMAND_LONG, param7 = 0) sets params 1..6; the values latch (no timeout, kept across
  disarm and re-arm, cleared only by a reboot); NaN leaves a set unchanged; values are clamped to [-1, 1]
  (PX4's output stage constrains; Commander ACKs DO_SET_ACTUATOR ACCEPTED unconditionally). param7 != 0
  addresses a set group PX4 does not have: real PX4 still ACKs ACCEPTED and FunctionActuatorSet ignores
  it; the emulator answers DENIED (the brief's choice: a wrong index then fails loudly in the SIL).
- Outputs only while armed and the kill switch is off; otherwise every channel sits at its disarmed PWM
  (PWM_MAIN_DISn from the params file; defaults 1500 us for the 3D rotor ESC = neutral, 1000 us for the
  counterbalance ESCs, 0 = no pulse for the servos, which then hold their last physical position; a
  non-zero disarmed PWM on a servo drives it there, as on the real board).
- Armed: value v in [-1, 1] -> PWM_MAIN_MINn + (v + 1) / 2 * (PWM_MAIN_MAXn - PWM_MAIN_MINn) (defaults
  1000 / 2000, centre 1500 = 0). A set that was never given a value outputs its disarmed PWM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.interfaces import PlantTruth
from sim.plant_config import PIXHAWK_6X_IMU, ImuConfig
from sim.px4.common import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_TYPE_GENERIC,
    BatteryModel,
    Px4Board,
    TxFrame,
    mavlink,
)
from sim.px4.params import ParamStore
from spero_onboard.core.frozen import fast_init
from spero_onboard.px4.board import BoardKind

MAV_CMD_DO_SET_ACTUATOR = 187
MSG_ID_RAW_RPM = 339
RAW_RPM_DEFAULT_INTERVAL_S = 0.2  # PX4's onboard-mode default for RAW_RPM is 5 Hz
_RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
_TX_RAW_RPM = TxFrame(mavlink.MAVLink_raw_rpm_message)  # wire order: frequency, index
_TX_SERVO_OUTPUT_RAW = TxFrame(mavlink.MAVLink_servo_output_raw_message)
_ZEROS8 = (0,) * 8
# (default min, max, disarmed) PWM per output 1..6 (MAIN1..6 carry sets 1..6 on this airframe)
_PWM_DEFAULTS = (
    (1000, 2000, 1500),  # 1 main rotor ESC, bidirectional: disarmed = neutral
    (1000, 2000, 1000),  # 2 counterbalance ESC left
    (1000, 2000, 1000),  # 3 counterbalance ESC right
    (1000, 2000, 0),  # 4 tilt servo left (no pulse when disarmed)
    (1000, 2000, 0),  # 5 tilt servo right
    (1000, 2000, 0),  # 6 CoP rail servo
)


@fast_init
@dataclass(frozen=True, slots=True)
class Fc1Outputs:
    """What FC1's outputs do to the plant, in the actuator space of ``PlantInputs``."""

    rotor_esc: float
    cb_throttle_left: float
    cb_throttle_right: float
    cb_tilt_left: float
    cb_tilt_right: float
    cop_rail: float


class Fc1Board(Px4Board):
    """FC1 reports MAV_TYPE_GENERIC (it flies nothing on its own; PX4 reports MAV_TYPE from its parameter,
    which the params file may set)."""

    mav_type = MAV_TYPE_GENERIC

    def __init__(
        self,
        *,
        port: int | None,
        params: ParamStore,
        system_id: int = 1,
        now_s: float = 0.0,
        raw_rpm_on_at_boot: bool = False,
        host: str = "127.0.0.1",
        remote: tuple[str, int] | None = None,
        ekf_noise_std_m: float = 0.0,
        seed: int = 0,
        battery: BatteryModel | None = None,
        reboot_duration_s: float = 3.0,
        signing_key: bytes | None = None,
        board_kind: BoardKind = BoardKind.PIXHAWK_6X,
        sitl_airframe: int = 10040,  # a SITL's airframe (sihsim_quadx)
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
            battery=battery or BatteryModel(cells=6),
            reboot_duration_s=reboot_duration_s,
            signing_key=signing_key,
            board_kind=board_kind,
            sitl_airframe=sitl_airframe,
            param_error=param_error,
            keep_first_partner=keep_first_partner,
            imu=imu,
        )
        self.actuator_values: list[float] = [math.nan] * 6  # latched, in [-1, 1]; NaN = never set
        # last physical servo command, held while outputs are off (PlantInputs defaults at power-up)
        self._held = [0.0, 0.0, -1.0]
        self.actuator_commands = 0
        self._limits: list[tuple[float, float, float]] = []
        self._limits_version = -1
        self._outputs: Fc1Outputs | None = None  # the last outputs() and what it was computed from
        self._outputs_key: tuple[object, ...] = ()
        self._add_stream(MSG_ID_RAW_RPM, RAW_RPM_DEFAULT_INTERVAL_S, self._msg_raw_rpm, on_at_boot=raw_rpm_on_at_boot)
        # PX4's onboard-mode default SERVO_OUTPUT_RAW_0 at 10 Hz: the PWM each MAIN output is driving now
        self._add_stream(mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 0.1, self._msg_servo_output_raw)

    # ------------------------------------------------------------------ outputs
    @property
    def outputs_active(self) -> bool:
        return self.armed and not self.kill_engaged and not self.rebooting and not self.terminated

    def _pwm_limits(self, i: int) -> tuple[float, float, float]:
        """(min, max, disarmed) PWM of output i+1 from PWM_MAIN_MINn/MAXn/DISn, cached per params version."""
        if self._limits_version != self.params.version:
            p = self.params
            self._limits = [
                (p.get(f"PWM_MAIN_MIN{n}", d[0]), p.get(f"PWM_MAIN_MAX{n}", d[1]), p.get(f"PWM_MAIN_DIS{n}", d[2]))
                for n, d in enumerate(_PWM_DEFAULTS, start=1)
            ]
            self._limits_version = self.params.version
        return self._limits[i]

    def _pwm_float(self) -> list[float]:
        """Per output, the PWM in us (0 = no pulse), unrounded."""
        self._pwm_limits(0)  # refresh the cached limits if the parameters changed
        if not self.outputs_active:
            return [dis for _lo, _hi, dis in self._limits]  # disarmed or killed: the disarmed PWM
        # PX4 outputs the disarmed value for a set never given a value (NaN)
        return [
            dis if math.isnan(v) else lo + (v + 1.0) * 0.5 * (hi - lo)
            for (lo, hi, dis), v in zip(self._limits, self.actuator_values, strict=True)
        ]

    @property
    def pwm_outputs(self) -> tuple[int, int, int, int, int, int]:
        o = [round(x) for x in self._pwm_float()]
        return (o[0], o[1], o[2], o[3], o[4], o[5])

    def outputs(self) -> Fc1Outputs:
        """The plant's view of the six outputs, derived from the PWM: a pulse maps back linearly to -1..+1
        (so a disarmed PWM of 1500 on a servo centres it, 1500 on the 3D ESC is neutral); no pulse (0) means
        an ESC stops (rotor 0 = no torque, counterbalance -1) and a servo holds its last position.

        What it depends on (the latched values, whether outputs are active, the parameters) is compared with
        the last call's; unchanged, the last result is returned (the held servo positions it set still hold)."""
        key = (self.outputs_active, self.params.version, *self.actuator_values)
        if key == self._outputs_key and self._outputs is not None:
            return self._outputs
        pwm = self._pwm_float()
        vals: list[float] = []
        for i in range(6):
            lo, hi, _ = self._limits[i]
            if pwm[i] <= 0.0:
                if i == 0:
                    vals.append(0.0)
                elif i < 3:
                    vals.append(-1.0)
                else:
                    vals.append(self._held[i - 3])
                continue
            v = 2.0 * (pwm[i] - lo) / (hi - lo) - 1.0 if hi > lo else 0.0
            v = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
            if i >= 3:
                self._held[i - 3] = v
            vals.append(v)
        self._outputs = Fc1Outputs(vals[0], vals[1], vals[2], vals[3], vals[4], vals[5])
        self._outputs_key = key
        return self._outputs

    # ------------------------------------------------------------------ board hooks
    def _on_reboot(self) -> None:
        self.actuator_values = [math.nan] * 6

    def _step_board(self, now_s: float, truth: PlantTruth) -> None:
        self.outputs()  # keeps the servos' held positions current even if the runner reads them less often

    def _handle_board_command(self, msg: mavlink.MAVLink_command_long_message, now_s: float) -> int | None:
        if msg.command != MAV_CMD_DO_SET_ACTUATOR:
            return None
        if not math.isfinite(msg.param7) or int(msg.param7 + 0.5) != 0:
            return MAV_RESULT_DENIED
        values = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6)
        for i, v in enumerate(values):
            if math.isnan(v):
                continue  # NaN: leave this set unchanged
            self.actuator_values[i] = -1.0 if v < -1.0 else (1.0 if v > 1.0 else float(v))
        self.actuator_commands += 1
        return MAV_RESULT_ACCEPTED

    def _load(self) -> float:
        if not self.outputs_active:
            return 0.0
        a = self.actuator_values
        cb = sum(0.0 if math.isnan(x) else (x + 1.0) * 0.5 for x in a[1:3]) / 2.0
        rotor = 0.0 if math.isnan(a[0]) else abs(a[0])
        return min(1.0, 0.5 * cb + 0.5 * rotor)

    def _msg_servo_output_raw(self, now_s: float) -> mavlink.MAVLink_message | bytes:
        """SERVO_OUTPUT_RAW port 0: outputs 1..6 (sets 1..6) in us, 0 = no pulse; 7, 8 unused."""
        o = self.pwm_outputs
        if self._fast_tx:  # wire order: time_usec, servo1..8, port, servo9..16 (0, the message's defaults)
            t_us = (self.time_boot_ms(now_s) * 1000) & 0xFFFFFFFF
            return _TX_SERVO_OUTPUT_RAW.frame(self._mav, t_us, o[0], o[1], o[2], o[3], o[4], o[5], 0, 0, 0, *_ZEROS8)
        return mavlink.MAVLink_servo_output_raw_message(
            (self.time_boot_ms(now_s) * 1000) & 0xFFFFFFFF, 0, o[0], o[1], o[2], o[3], o[4], o[5], 0, 0
        )

    def _msg_raw_rpm(self, now_s: float) -> mavlink.MAVLink_message | bytes | None:
        t = self._truth
        if t is None:
            return None
        # index 1 and 2 go out with index 0, in order
        if self._fast_tx:  # each frame built at its own sequence number, just before it is queued
            mav = self._mav
            self._queue(_TX_RAW_RPM.frame(mav, t.rotor_speed_rad_s * _RAD_S_TO_RPM, 0))
            self._queue(_TX_RAW_RPM.frame(mav, t.cb_speed_left_rad_s * _RAD_S_TO_RPM, 1))
            return _TX_RAW_RPM.frame(mav, t.cb_speed_right_rad_s * _RAD_S_TO_RPM, 2)
        self._queue(mavlink.MAVLink_raw_rpm_message(0, t.rotor_speed_rad_s * _RAD_S_TO_RPM))
        self._queue(mavlink.MAVLink_raw_rpm_message(1, t.cb_speed_left_rad_s * _RAD_S_TO_RPM))
        return mavlink.MAVLink_raw_rpm_message(2, t.cb_speed_right_rad_s * _RAD_S_TO_RPM)
