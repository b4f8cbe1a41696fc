"""The pilot's switches and stick from FC2's RC_CHANNELS (pure; channel numbers and thresholds from [rc]).

The forward-thrust slider (``thrust_channel``, 0..1) feeds ``ModeInputs.forward_thrust_stick``; on RC loss
it goes to zero like the yaw stick.

RC loss: no RC_CHANNELS for ``loss_timeout_s``, a message with fewer channels than the mapping needs,
or any mapped channel outside the valid pulse range (0 and 65535 mean "unused" in RC_CHANNELS) makes
the RC invalid. Invalid RC keeps the LAST VALID switch positions (the daemon never disarms or changes
mode because a receiver dropped out; the flight-mode core sees ``rc_ok = False`` and applies its
RC-loss rules), except the yaw-rate stick, which goes to zero.
"""

from __future__ import annotations

from dataclasses import dataclass

from spero_onboard.config.schema import RcConfig
from spero_onboard.core.frozen import fast_init
from spero_onboard.core.states import Command
from spero_onboard.links.telemetry import RcChannels


@fast_init
@dataclass(frozen=True, slots=True)
class RcInput:
    kill: bool
    arm: bool
    command: Command
    yaw_rate_stick_rad_s: float
    valid: bool
    reason: str  # why invalid ("" when valid)
    forward_thrust: float = 0.0  # 0..1 (counterbalance forward thrust in FORWARD_FLIGHT)


NO_RC = RcInput(kill=False, arm=False, command=Command.NULL, yaw_rate_stick_rad_s=0.0, valid=False, reason="no RC yet")


def _pulse(rc: RcChannels, channel: int) -> int:
    return rc.channels_us[channel - 1] if 1 <= channel <= len(rc.channels_us) else 0


def mode_position(pulse_us: int, cfg: RcConfig) -> Command:
    """The 3-position switch: low / middle / high -> ``cfg.mode_positions``."""
    if pulse_us < cfg.mode_low_below_us:
        return cfg.mode_positions[0]
    if pulse_us > cfg.mode_high_above_us:
        return cfg.mode_positions[2]
    return cfg.mode_positions[1]


def yaw_rate_from_stick(pulse_us: int, cfg: RcConfig) -> float:
    """Yaw-rate command (rad/s, + = rotor spin direction) as PX4 main shapes FC2's yaw stick
    (``math::expo_deadzone``): the dead zone cut out and the rest rescaled to 0..1, then the expo
    (1 - e) x + e x^3, times the full-stick rate."""
    offset = pulse_us - cfg.yaw_center_us
    if abs(offset) <= cfg.yaw_deadband_us:
        return 0.0
    span = cfg.yaw_span_us - cfg.yaw_deadband_us
    x = min(1.0, (abs(offset) - cfg.yaw_deadband_us) / span)
    e = cfg.yaw_expo
    mag = (1.0 - e) * x + e * x * x * x
    rate = mag * cfg.yaw_rate_max_rad_s * (1.0 if offset > 0 else -1.0)
    return -rate if cfg.yaw_reversed else rate


def thrust_from_channel(pulse_us: int, cfg: RcConfig) -> float:
    """The forward-thrust slider as 0..1 (clamped)."""
    frac = (pulse_us - cfg.thrust_min_us) / (cfg.thrust_max_us - cfg.thrust_min_us)
    return max(0.0, min(1.0, frac))


def _invalid_reason(rc: RcChannels | None, cfg: RcConfig, now_ns: int) -> str:
    if rc is None:
        return "no RC_CHANNELS received"
    age_s = (now_ns - rc.t_ns) / 1e9
    if age_s > cfg.loss_timeout_s:
        return f"RC_CHANNELS {age_s:.2f} s old (loss after {cfg.loss_timeout_s} s)"
    # the forward-thrust slider is not needed to fly safely: a missing or bad slider only means no thrust
    needed = max(cfg.kill_channel, cfg.arm_channel, cfg.mode_channel, cfg.yaw_channel)
    if rc.chancount < needed:
        return f"RC reports {rc.chancount} channels, the mapping needs {needed}"
    for name, ch in (
        ("kill", cfg.kill_channel),
        ("arm", cfg.arm_channel),
        ("mode", cfg.mode_channel),
        ("yaw", cfg.yaw_channel),
    ):
        us = _pulse(rc, ch)
        if not cfg.valid_min_us <= us <= cfg.valid_max_us:
            return f"RC {name} channel {ch} pulse {us} us outside {cfg.valid_min_us}..{cfg.valid_max_us}"
    return ""


def _thrust(rc: RcChannels, cfg: RcConfig) -> float:
    """The slider, or 0 when the transmitter does not send it or its pulse is invalid."""
    if rc.chancount < cfg.thrust_channel:
        return 0.0
    us = _pulse(rc, cfg.thrust_channel)
    if not cfg.valid_min_us <= us <= cfg.valid_max_us:
        return 0.0
    return thrust_from_channel(us, cfg)


class RcMapper:
    """RC_CHANNELS -> RcInput, remembering the last valid switch positions across an RC loss."""

    def __init__(self, cfg: RcConfig) -> None:
        self.cfg = cfg
        self._last_valid: RcInput = NO_RC
        self.losses = 0
        self._was_valid = False
        self._mapped: RcChannels | None = None  # the RC_CHANNELS that gave ``_last_valid``, while still valid

    def map(self, rc: RcChannels | None, now_ns: int) -> RcInput:
        # the same RC_CHANNELS as the last valid mapping (RC comes at ~20 Hz, the tick at 100 Hz) and not yet
        # stale: the same result (every other check of _invalid_reason depends on rc and cfg alone)
        if rc is not None and rc is self._mapped and not (now_ns - rc.t_ns) / 1e9 > self.cfg.loss_timeout_s:
            return self._last_valid
        self._mapped = None
        reason = _invalid_reason(rc, self.cfg, now_ns)
        if reason or rc is None:
            if self._was_valid:
                self.losses += 1
            self._was_valid = False
            last = self._last_valid
            return RcInput(last.kill, last.arm, last.command, 0.0, False, reason or "no RC")
        cfg = self.cfg
        result = RcInput(
            kill=_pulse(rc, cfg.kill_channel) > cfg.kill_above_us,
            arm=_pulse(rc, cfg.arm_channel) > cfg.arm_above_us,
            command=mode_position(_pulse(rc, cfg.mode_channel), cfg),
            yaw_rate_stick_rad_s=yaw_rate_from_stick(_pulse(rc, cfg.yaw_channel), cfg),
            valid=True,
            reason="",
            forward_thrust=_thrust(rc, cfg),
        )
        self._last_valid = result
        self._was_valid = True
        self._mapped = rc
        return result
