"""The optional lift-loss feedforward through FC2 (SPEC section 5, beyond the paper; `[control] lift_feedforward`).

While the rotor's lift changes (the transitional states), FC2's altitude loop only sees the loss as a
disturbance that its integrator absorbs after the fact. With the feedforward on, the daemon flies FC2 in
PX4 offboard mode through each transition: position hold at where the transition began, yaw held, and an
acceleration feedforward of -ΔL/m (NED: upwards for a loss), ΔL = the rotor lift lost since the transition
began, L(rotor speed at its start) − L(measured rotor speed), from the paper's model (FC2's integrator has
already absorbed the lift at the start: 80 rad/s for the forward transition, a stopped rotor for the
backward one, where ΔL is negative and the feedforward pushes down as the lift comes back);
it hands back to position mode as the transition ends. PX4 wants the setpoint stream before
it accepts offboard and drops back to position mode by itself if the stream stops (COM_OF_LOSS_T), so a
dead daemon leaves FC2 in the pilot's hands.

Pure: ``LiftFeedforward.update(...)`` returns what to send; the app sends it over FC2's link.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from spero_onboard.core.frozen import fast_init
from spero_onboard.core.params import VehicleParams
from spero_onboard.core.states import FlightState

TRANSITIONAL = frozenset(
    {
        FlightState.DECELERATION_PREPARATION,
        FlightState.ROTOR_DECELERATION,
        FlightState.FORWARD_FLIGHT_INITIATION,
        FlightState.VTOL_INITIATION,
        FlightState.ROTOR_ACCELERATION,
    }
)
PX4_CUSTOM_MAIN_MODE_POSCTL = 3
PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6
# SET_POSITION_TARGET_LOCAL_NED type_mask: use position, velocity, acceleration and yaw; ignore yaw rate
TYPE_MASK_POS_VEL_ACC_YAW = 1 << 11
MODE_RETRY_NS = 500_000_000


@dataclass(frozen=True, slots=True)
class OffboardSetpoint:
    pos_ned_m: tuple[float, float, float]
    acc_ned_m_s2: tuple[float, float, float]
    yaw_rad: float


@fast_init
@dataclass(frozen=True, slots=True)
class LiftFfActions:
    setpoint: OffboardSetpoint | None = None
    mode: int | None = None  # PX4 custom main mode to request (offboard or position), None = no change


_NO_ACTIONS = LiftFfActions()  # what update answers outside the transitions, nearly every tick (frozen: shared)


@dataclass
class LiftFeedforward:
    params: VehicleParams
    hover_rad_s: float
    rate_hz: float = 20.0
    active: bool = False
    hold_ned_m: tuple[float, float, float] | None = None
    yaw_rad: float = 0.0
    _next_send_ns: int = 0
    _lift_ref_n: float = 0.0
    _last_mode_ns: int = -(10**18)
    offboard_requests: int = field(default=0)
    handbacks: int = field(default=0)

    def lift_n(self, rotor_speed_rad_s: float | None) -> float:
        """The rotor's lift by the paper's model; an unknown speed counts as stopped."""
        omega = 0.0 if rotor_speed_rad_s is None or not math.isfinite(rotor_speed_rad_s) else rotor_speed_rad_s
        return self.params.rotor_lift_n(min(abs(omega), self.hover_rad_s))

    def delta_lift_n(self, rotor_speed_rad_s: float | None) -> float:
        """Lift lost since the transition began (negative when it came back)."""
        return self._lift_ref_n - self.lift_n(rotor_speed_rad_s)

    def shift_hold(self, delta_ned_m: tuple[float, float, float]) -> None:
        """The mocap frame moved under the vehicle (the relay accepted a pose jump, and FC2's EKF resets to it):
        move the held position with it, as PX4's own position mode moves its setpoint on an estimator reset,
        or FC2 would fly the vehicle the jump's length to the old place's new coordinates."""
        if self.hold_ned_m is not None:
            h = self.hold_ned_m
            self.hold_ned_m = (h[0] + delta_ned_m[0], h[1] + delta_ned_m[1], h[2] + delta_ned_m[2])

    def update(
        self,
        state: FlightState,
        rotor_speed_rad_s: float | None,
        pos_ned_m: tuple[float, float, float] | None,
        yaw_rad: float | None,
        *,
        fc2_offboard: bool,
        now_ns: int,
    ) -> LiftFfActions:
        want = state in TRANSITIONAL and pos_ned_m is not None
        if want and not self.active:
            assert pos_ned_m is not None
            self.active = True
            self.hold_ned_m = pos_ned_m
            self.yaw_rad = yaw_rad if yaw_rad is not None else 0.0
            self._lift_ref_n = self.lift_n(rotor_speed_rad_s)
            self._next_send_ns = now_ns
        if not want and self.active:
            self.active = False
            self.hold_ned_m = None
        if not self.active:
            # hand back: FC2 still in offboard after the transition → ask for position mode (retried)
            if fc2_offboard and now_ns - self._last_mode_ns >= MODE_RETRY_NS:
                self._last_mode_ns = now_ns
                self.handbacks += 1
                return LiftFfActions(mode=PX4_CUSTOM_MAIN_MODE_POSCTL)
            return _NO_ACTIONS
        setpoint = None
        if now_ns >= self._next_send_ns:
            self._next_send_ns = now_ns + round(1e9 / self.rate_hz)
            assert self.hold_ned_m is not None
            acc_z = -self.delta_lift_n(rotor_speed_rad_s) / self.params.mass_kg
            setpoint = OffboardSetpoint(self.hold_ned_m, (0.0, 0.0, acc_z), self.yaw_rad)
        mode = None
        # PX4 accepts offboard only once the stream runs: ask from the second setpoint on, until it took
        if not fc2_offboard and setpoint is None and now_ns - self._last_mode_ns >= MODE_RETRY_NS:
            self._last_mode_ns = now_ns
            self.offboard_requests += 1
            mode = PX4_CUSTOM_MAIN_MODE_OFFBOARD
        return LiftFfActions(setpoint=setpoint, mode=mode)
