"""The scripted pilot: a scenario's timed switch and stick actions, and the reactions a human pilot has.

The pilot flies as the paper's did, through a standard transmitter only: body-x/y velocity, altitude
(climb-rate stick) and yaw-rate sticks, the kill and arm switches, the 3-position State Command switch,
and the wing-flip channel that goes to the top-rotor receiver. It also reacts like a person to the
daemon's "flip wing" announcement (seen as STATUSTEXT on the ground station), after a reaction time.

Pure: ``command(t_s)`` returns what the sticks and switches are at time t; the runner turns that into
RC channel pulses with an ``RcMap`` (the transmitter's channel map, read from the same config the
daemon and PX4 use).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from spero_onboard.core.states import Command


@dataclass(frozen=True, slots=True)
class PilotCommand:
    kill: bool = False
    arm: bool = False
    mode: Command = Command.NULL
    # sticks in [-1, 1]: body-x velocity (pitch stick), body-y velocity (roll stick), climb (throttle
    # stick, 0 = hold altitude), yaw rate (yaw stick, + = rotor spin direction)
    vx_stick: float = 0.0
    vy_stick: float = 0.0
    climb_stick: float = -1.0  # on the ground the throttle stick sits at the bottom
    yaw_stick: float = 0.0
    thrust: float = 0.0  # forward-thrust slider 0..1 (counterbalance thrust in forward flight)
    flip_same: bool = False  # wing-flip channel: False = opposite (VTOL), True = same (forward flight)


@dataclass(frozen=True, slots=True)
class Action:
    """At ``t_s`` set the named PilotCommand fields (e.g. Action(4.0, mode=Command.VTOL))."""

    t_s: float
    changes: tuple[tuple[str, object], ...]

    @staticmethod
    def at(t_s: float, **changes: object) -> Action:
        for name in changes:
            if name not in PilotCommand.__dataclass_fields__:
                raise ValueError(f"pilot action at {t_s} s: unknown control {name!r}")
        return Action(t_s, tuple(sorted(changes.items())))


@dataclass(frozen=True, slots=True)
class RcMap:
    """The transmitter's channel map (1-based channel numbers) and switch pulse values, in us."""

    roll: int = 1
    pitch: int = 2
    throttle: int = 3
    yaw: int = 4
    kill: int = 5
    arm: int = 6
    mode: int = 7
    thrust: int = 8
    flip: int = 9  # received by the top-rotor receiver (bound to the same transmitter), not by the boards
    channel_count: int = 16
    low_us: int = 1000
    mid_us: int = 1500
    high_us: int = 2000

    def encode(self, cmd: PilotCommand) -> list[int]:
        ch = [self.mid_us] * self.channel_count
        half = (self.high_us - self.low_us) / 2.0

        def stick(v: float) -> int:
            return round(self.mid_us + max(-1.0, min(1.0, v)) * half)

        ch[self.roll - 1] = stick(cmd.vy_stick)
        ch[self.pitch - 1] = stick(cmd.vx_stick)
        ch[self.throttle - 1] = stick(cmd.climb_stick)
        ch[self.yaw - 1] = stick(cmd.yaw_stick)
        ch[self.kill - 1] = self.high_us if cmd.kill else self.low_us
        ch[self.arm - 1] = self.high_us if cmd.arm else self.low_us
        ch[self.mode - 1] = (self.low_us, self.mid_us, self.high_us)[int(cmd.mode)]
        ch[self.thrust - 1] = round(self.low_us + max(0.0, min(1.0, cmd.thrust)) * (self.high_us - self.low_us))
        ch[self.flip - 1] = self.high_us if cmd.flip_same else self.low_us
        return ch


class ScriptedPilot:
    """Plays a timed list of actions; flips the wing when the daemon asks, after a reaction time."""

    def __init__(self, actions: Sequence[Action], flip_reaction_s: float = 0.5, obeys_flip: bool = True) -> None:
        self._actions = sorted(actions, key=lambda a: a.t_s)
        self._next = 0
        self._cmd = PilotCommand()
        self._flip_reaction_s = flip_reaction_s
        self._obeys_flip = obeys_flip
        self._flip_due: tuple[float, bool] | None = None

    def on_statustext(self, text: str, t_s: float) -> None:
        """The ground station showed a STATUSTEXT; a human reacts to 'flip wing to SAME/OPPOSITE'."""
        lowered = text.lower()
        if "flip wing" not in lowered or not self._obeys_flip:
            return
        if "same" in lowered:
            self._flip_due = (t_s + self._flip_reaction_s, True)
        elif "opposite" in lowered:
            self._flip_due = (t_s + self._flip_reaction_s, False)

    def command(self, t_s: float) -> PilotCommand:
        while self._next < len(self._actions) and self._actions[self._next].t_s <= t_s:
            action = self._actions[self._next]
            self._cmd = replace(self._cmd, **dict(action.changes))  # type: ignore[arg-type]
            self._next += 1
        if self._flip_due is not None and t_s >= self._flip_due[0]:
            self._cmd = replace(self._cmd, flip_same=self._flip_due[1])
            self._flip_due = None
        return self._cmd
