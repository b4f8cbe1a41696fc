"""The paper's flight phases (a)–(f) of its error figure, from a flight's state sequence (pure).

(a) takeoff, (b) VTOL, (c) forward transition, (d) forward flight, (e) backward transition, (f) landing
(paper, "Time traces of the error between commanded and measured position and attitude"). One function,
``flight_phases``, used by the sim's report (``sim.report.phase_of_ticks``: the daemon's state, the plant's
ground contact, the climb stick, per tick) and by ``spero-onboard plot`` on the daemon's own logs (the states
of the events log, FC2's landed state, FC2's vertical setpoint), so that both cut a flight the same way.
Only airborne samples belong to a phase (on the ground there is nothing to track). Per sample, in time order:

- (c) every contiguous run of DECELERATION_PREPARATION, ROTOR_DECELERATION, FORWARD_FLIGHT_INITIATION;
  (d) FORWARD_FLIGHT; (e) VTOL_INITIATION, ROTOR_ACCELERATION (an abort ends its run where the state
  changes: the next run is whatever the state machine went to).
- Every other airborne sample (VTOL, or a spin-up that lifted off) is VTOL flight, cut by the pilot's
  climb stick: until the stick has been centred for ``settle_s`` (and the vehicle airborne) after the
  first lift-off it is (a) takeoff (the sim's hover RMSE is phase (b): ``HOVER_SETTLE_S``).
- The VTOL flight after the last transition, when a touchdown follows, is (f) landing: all of it when that
  transition was a backward one (the paper's flight), else (a flight without transitions, or one that
  ended after an aborted forward transition) from the start of the pilot's last climb or descent input;
  the rest of the VTOL flight is (b).

``climbing[i]`` is "the pilot's throttle stick is off centre" (the sim's ``climb_stick``; from a flight
log, FC2's vertical position setpoint moving, which is what the stick does in PX4's position mode).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from spero_onboard.core.states import FlightState

S = FlightState

HOVER_SETTLE_S = 3.0
FORWARD_TRANSITION = frozenset({S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION, S.FORWARD_FLIGHT_INITIATION})
BACKWARD_TRANSITION = frozenset({S.VTOL_INITIATION, S.ROTOR_ACCELERATION})
PHASE_NAMES = {
    "a": "takeoff",
    "b": "VTOL",
    "c": "forward transition",
    "d": "forward flight",
    "e": "backward transition",
    "f": "landing",
}


@dataclass(frozen=True, slots=True)
class Phase:
    """One phase: samples ``start`` (first) to ``stop`` (one past the last), times of those samples. A phase
    may hold a few landed samples (a bounce on touchdown): they belong to no phase's statistics."""

    label: str  # "a" .. "f"
    start: int
    stop: int
    t_start_s: float
    t_end_s: float  # the time of the last sample in the phase

    @property
    def name(self) -> str:
        return PHASE_NAMES[self.label]

    @property
    def title(self) -> str:
        return f"({self.label}) {self.name}"


def _kind(state: FlightState) -> str:
    if state in FORWARD_TRANSITION:
        return "c"
    if state is S.FORWARD_FLIGHT:
        return "d"
    if state in BACKWARD_TRANSITION:
        return "e"
    return "v"  # VTOL flight: split into a / b / f below


def flight_phases(
    t_s: Sequence[float],
    states: Sequence[int | FlightState | None],
    landed: Sequence[bool],
    climbing: Sequence[bool],
    *,
    settle_s: float = HOVER_SETTLE_S,
) -> list[Phase]:
    """The phases of a flight sampled at ``t_s`` (seconds, increasing), in time order. ``states[i]`` is the
    daemon's state (None or a negative number: not known yet), ``landed[i]`` FC2's landed state."""
    n = len(t_s)
    if not (len(states) == len(landed) == len(climbing) == n):
        raise ValueError("flight_phases: t_s, states, landed and climbing must have the same length")
    labels: list[str | None] = [None] * n
    for i in range(n):
        st = states[i]
        if st is None or int(st) < 0 or landed[i] or int(st) in (S.DISARMED, S.KILL, S.ARMED):
            continue
        labels[i] = _kind(S(int(st)))
    # (a) takeoff: VTOL flight from the first lift-off until the climb stick has been centred settle_s
    last_climb_t = -float("inf")
    takeoff_done = False
    for i in range(n):
        if climbing[i] or landed[i]:
            last_climb_t = t_s[i]
        if labels[i] is None:
            continue
        if labels[i] != "v":
            takeoff_done = True  # a transition ends the takeoff whatever the stick did
            continue
        if not takeoff_done:
            if t_s[i] - last_climb_t >= settle_s:
                takeoff_done = True
            else:
                labels[i] = "a"
    # (f) landing: the VTOL flight after the last transition, if it ends in a touchdown
    runs = _runs(labels)
    last_transition = max((r for r in runs if r[0] in ("c", "d", "e")), key=lambda r: r[2], default=None)
    after = [r for r in runs if r[0] == "v" and (last_transition is None or r[1] >= last_transition[2])]
    if after and any(landed[j] for j in range(after[-1][2], n)):
        if last_transition is not None and last_transition[0] == "e":
            start = after[0][1]  # the paper's flight: everything back in VTOL after the backward transition
        else:
            _, a, b = after[-1]  # from the start of the pilot's last climb / descent input in the last run
            start = b
            j = b - 1
            while j >= a and not climbing[j]:
                j -= 1
            while j >= a and climbing[j]:
                start = j
                j -= 1
        for _lab, a, b in after:
            for j in range(max(a, start), b):
                labels[j] = "f"
    out: list[Phase] = []
    for label, a, b in _runs(labels):
        lab = "b" if label == "v" else label
        if out and out[-1].label == lab:  # the same phase again after a few landed samples (a bounce)
            prev = out.pop()
            a = prev.start
        out.append(Phase(lab, a, b, t_s[a], t_s[b - 1]))
    return out


def _runs(labels: Sequence[str | None]) -> list[tuple[str, int, int]]:
    """(label, start, stop) of each contiguous run of the same non-None label."""
    out: list[tuple[str, int, int]] = []
    i = 0
    n = len(labels)
    while i < n:
        lab = labels[i]
        if lab is None:
            i += 1
            continue
        j = i
        while j + 1 < n and labels[j + 1] == lab:
            j += 1
        out.append((lab, i, j + 1))
        i = j + 1
    return out
