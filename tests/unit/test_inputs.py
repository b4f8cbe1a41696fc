"""RC mapping: channel numbers and thresholds from [rc], the 3-position switch, the yaw stick, RC loss."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.app.inputs import RcInput, RcMapper, mode_position, yaw_rate_from_stick
from spero_onboard.config.schema import RcConfig
from spero_onboard.core.states import Command
from spero_onboard.links.telemetry import RcChannels

pytestmark = pytest.mark.unit

CFG = RcConfig()
S = 1_000_000_000


def rc(t_ns: int = 0, chancount: int = 8, **by_channel: int) -> RcChannels:
    chans = [1500] * 8 + [65535] * 10
    chans[CFG.kill_channel - 1] = 1000
    chans[CFG.arm_channel - 1] = 1000
    chans[CFG.mode_channel - 1] = 1000
    for name, us in by_channel.items():
        chans[int(name[2:]) - 1] = us
    return RcChannels(tuple(chans), chancount, 255, t_ns)


@pytest.mark.parametrize(
    ("pulse", "expected"),
    [(1000, Command.NULL), (1299, Command.NULL), (1300, Command.VTOL), (1500, Command.VTOL), (1700, Command.VTOL),
     (1701, Command.FORWARD_FLIGHT), (2000, Command.FORWARD_FLIGHT)],
)  # fmt: skip
def test_three_position_switch(pulse: int, expected: Command) -> None:
    assert mode_position(pulse, CFG) is expected


def test_switch_positions_follow_config() -> None:
    cfg = RcConfig(mode_positions=(Command.FORWARD_FLIGHT, Command.VTOL, Command.NULL))
    assert mode_position(1000, cfg) is Command.FORWARD_FLIGHT
    assert mode_position(2000, cfg) is Command.NULL


def test_kill_and_arm_thresholds_on_configured_channels() -> None:
    m = RcMapper(CFG)
    out = m.map(rc(ch5=1751, ch6=1750), 0)
    assert out.valid
    assert out.kill is True  # above 1750
    assert out.arm is False  # not above 1750
    cfg = RcConfig(kill_channel=8, arm_channel=5)
    out = RcMapper(cfg).map(rc(ch5=1900, ch8=1000), 0)
    assert out.kill is False
    assert out.arm is True


def test_yaw_stick_deadband_scaling_and_reverse() -> None:
    assert yaw_rate_from_stick(1510, CFG) == 0.0
    assert yaw_rate_from_stick(2000, CFG) == pytest.approx(CFG.yaw_rate_max_rad_s)
    assert yaw_rate_from_stick(1000, CFG) == pytest.approx(-CFG.yaw_rate_max_rad_s)
    half = 1500 + CFG.yaw_deadband_us + (CFG.yaw_span_us - CFG.yaw_deadband_us) // 2
    # PX4's expo: (1 - e) x + e x^3 of the stick beyond the dead zone (x = 0.5 here), typed out on purpose
    assert yaw_rate_from_stick(half, CFG) == pytest.approx((0.4 * 0.5 + 0.6 * 0.125) * CFG.yaw_rate_max_rad_s)
    linear = RcConfig(yaw_expo=0.0)
    assert yaw_rate_from_stick(half, linear) == pytest.approx(CFG.yaw_rate_max_rad_s / 2, rel=1e-3)
    assert yaw_rate_from_stick(2200, CFG) == pytest.approx(CFG.yaw_rate_max_rad_s)  # clamped
    assert yaw_rate_from_stick(2000, RcConfig(yaw_reversed=True)) == pytest.approx(-CFG.yaw_rate_max_rad_s)


def test_rc_loss_by_age_keeps_last_switches_and_zeroes_yaw() -> None:
    m = RcMapper(CFG)
    msg = rc(0, ch6=2000, ch7=1500, ch4=2000)
    live = m.map(msg, int(0.4 * S))
    assert live.valid
    assert live.arm
    assert live.command is Command.VTOL
    assert live.yaw_rate_stick_rad_s > 0
    lost = m.map(msg, int(0.6 * S))
    assert not lost.valid
    assert "old" in lost.reason
    assert lost.arm  # never disarm because the receiver dropped out
    assert lost.command is Command.VTOL
    assert lost.yaw_rate_stick_rad_s == 0.0
    assert m.losses == 1


@pytest.mark.parametrize(
    ("msg", "why"),
    [
        (None, "no RC_CHANNELS"),
        (rc(chancount=4), "channels"),
        (rc(ch7=0), "outside"),
        (rc(ch5=65535), "outside"),
    ],
    ids=["none", "too-few-channels", "zero-pulse", "unused-marker"],
)
def test_invalid_rc_is_named(msg: RcChannels | None, why: str) -> None:
    out = RcMapper(CFG).map(msg, 0)
    assert not out.valid
    assert why in out.reason
    assert out.arm is False  # no valid RC ever seen: switches are off
    assert out.kill is False


def test_forward_thrust_slider_scaled_clamped_and_zero_on_loss() -> None:
    m = RcMapper(CFG)
    assert m.map(rc(ch8=1000), 0).forward_thrust == 0.0
    assert m.map(rc(ch8=1750), 0).forward_thrust == pytest.approx(0.75)
    assert m.map(rc(ch8=2100), 0).forward_thrust == 1.0
    assert m.map(rc(0, ch8=2000), S).forward_thrust == 0.0  # RC lost
    other = RcMapper(RcConfig(thrust_channel=3)).map(rc(ch3=1500, ch8=1000), 0)
    assert other.forward_thrust == pytest.approx(0.5)


def test_a_transmitter_without_the_thrust_slider_still_flies() -> None:
    # 7 channels (no slider on channel 8), or an unused/bad pulse there: RC stays valid, thrust 0
    for msg in (rc(chancount=7), rc(ch8=65535), rc(ch8=0)):
        out = RcMapper(CFG).map(msg, 0)
        assert out.valid, out.reason
        assert out.forward_thrust == 0.0


def test_the_yaw_stick_gives_the_daemon_and_fc2_the_same_rate() -> None:
    """SPEC section 5: the daemon's yaw rate follows the stick as PX4 does. The emulated FC2 (sim/px4) shapes it
    with the shipped parameter file's MAN_DEADZONE and MPC_MAN_Y_MAX and PX4's fixed expo (its own
    expo_deadzone, written apart from the daemon's); the daemon's defaults must give the same rate at every
    pulse, or the two rate feedforwards differ while the stick is deflected and the loops fight."""
    from sim.px4.mc_control import STICK_YAW_EXPO, McGains, expo_deadzone
    from sim.px4.params import ParamStore, default_params_path, load_params_file

    g = McGains.from_params(ParamStore(load_params_file(default_params_path("fc2"))))
    assert "MAN_DEADZONE" not in g.missing
    assert "MPC_MAN_Y_MAX" not in g.missing
    for pulse in range(1000, 2001, 5):
        want = expo_deadzone((pulse - 1500) / 500.0, STICK_YAW_EXPO, g.yaw_deadzone) * g.man_yaw_max_rad_s
        assert yaw_rate_from_stick(pulse, CFG) == pytest.approx(want, abs=2e-4), pulse


class _Uncached(RcMapper):
    """The mapping computed from the RC_CHANNELS every call (what ``map`` did before it kept the last one)."""

    def map(self, rc: RcChannels | None, now_ns: int) -> RcInput:
        self._mapped = None
        return super().map(rc, now_ns)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_the_mapping_kept_for_the_same_rc_channels_is_the_one_computed_again(data: st.DataObject) -> None:
    """``RcMapper.map`` returns its last valid mapping again for the same RC_CHANNELS while it is fresh: over any
    sequence of RC messages (valid, out-of-range pulses, too few channels), repeats and times (losses by age
    included) the same inputs and loss counts as computing every mapping again."""
    pulses = st.sampled_from([900, 1000, 1300, 1500, 1800, 2000, 2200])
    msgs = [
        rc(t * S // 20, data.draw(st.sampled_from([4, 8])), ch5=data.draw(pulses), ch7=data.draw(pulses))
        for t in range(data.draw(st.integers(1, 4)))
    ]
    cached, fresh = RcMapper(CFG), _Uncached(CFG)
    now = 0
    for _ in range(data.draw(st.integers(1, 30))):
        now += data.draw(st.sampled_from([0, S // 100, S // 10, S // 2, 2 * S]))
        msg = data.draw(st.none() | st.sampled_from(msgs))
        assert cached.map(msg, now) == fresh.map(msg, now)
        assert cached.losses == fresh.losses
