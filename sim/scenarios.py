"""Scenarios: what the scripted pilot does, which faults happen when, and what must hold at the end.

A scenario is data: a list of pilot actions, a duration, optional faults, and the expectations the
report checks (states reached in order, the state the flight must end in). To add one, write a
function returning a ``Scenario`` and register it in ``SCENARIOS``; to add a fault, see sim/faults.py.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from sim.pilot import Action
from sim.verdicts import Bound
from spero_onboard.core.states import Command, FlightState

S = FlightState

# The paper's order of states for the bidirectional flight (issue 7).
PAPER_ORDER: tuple[FlightState, ...] = (
    S.DISARMED,
    S.ARMED,
    S.ROTOR_SPIN_UP,
    S.VTOL,
    S.DECELERATION_PREPARATION,
    S.ROTOR_DECELERATION,
    S.FORWARD_FLIGHT_INITIATION,
    S.FORWARD_FLIGHT,
    S.VTOL_INITIATION,
    S.ROTOR_ACCELERATION,
    S.VTOL,
    S.ARMED,
    S.DISARMED,
)


@dataclass(frozen=True, slots=True)
class FaultSpec:
    name: str
    t_s: float
    duration_s: float | None = None  # None = stays


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    actions: tuple[Action, ...]
    expected_states: tuple[FlightState, ...] | None = None  # exact sequence of states entered
    must_visit: tuple[FlightState, ...] = ()  # in this order, not necessarily contiguous
    never_visit: tuple[FlightState, ...] = ()  # never entered (a fault that must abort the forward transition)
    final_state: FlightState | None = S.DISARMED
    faults: tuple[FaultSpec, ...] = ()
    open_air: bool = False  # beyond the room (trimmed forward flight): no geofence
    pilot_obeys_flip: bool = True
    require_fw_s: float = 0.0  # > 0: FC2 must fly FW with the quads off at least this long (trimmed flight)
    extra: dict[str, float] = field(default_factory=dict)
    bounds: tuple[Bound, ...] = ()  # what the fault must respect (sim/verdicts.py); the report checks each
    max_restarts: int = 0  # daemon restarts the supervisor may make (more: a restart storm, the scenario fails)
    profile: str | None = None  # the world it flies unless told otherwise (None: sim/profiles.py DEFAULT_PROFILE)


def _takeoff_and_hover(t0: float) -> list[Action]:
    """Arm, spin up on the table, climb about 1.2 m, hover with yaw inputs (the paper's takeoff and VTOL)."""
    return [
        Action.at(t0 + 2.0, arm=True),
        Action.at(t0 + 4.0, mode=Command.VTOL),
        Action.at(t0 + 9.0, climb_stick=0.15),
        Action.at(t0 + 12.0, climb_stick=0.0),
        Action.at(t0 + 16.0, yaw_stick=0.3),
        Action.at(t0 + 18.0, yaw_stick=0.0),
        Action.at(t0 + 22.0, yaw_stick=-0.3),
        Action.at(t0 + 24.0, yaw_stick=0.0),
    ]


def _land_and_disarm(t0: float) -> list[Action]:
    return [
        Action.at(t0, climb_stick=-0.3),
        Action.at(t0 + 8.0, climb_stick=-1.0, mode=Command.NULL),
        Action.at(t0 + 13.0, arm=False),
    ]


def bidirectional() -> Scenario:
    actions = [
        *_takeoff_and_hover(0.0),
        Action.at(40.0, mode=Command.FORWARD_FLIGHT),
        # forward flight across the room with quad assist: 1 m/s for 5 s, a little counterbalance thrust
        Action.at(50.0, vx_stick=0.1, thrust=0.05),
        Action.at(55.0, vx_stick=0.0, thrust=0.0),
        Action.at(72.0, mode=Command.VTOL),
        Action.at(80.0, yaw_stick=0.3),
        Action.at(82.0, yaw_stick=0.0),
        *_land_and_disarm(95.0),
    ]
    return Scenario(
        name="bidirectional",
        description="the paper's flight: takeoff, VTOL, forward transition, forward flight, backward "
        "transition, VTOL, landing (about 120 s)",
        duration_s=118.0,
        actions=tuple(actions),
        expected_states=PAPER_ORDER,
    )


def hover() -> Scenario:
    actions = [*_takeoff_and_hover(0.0), *_land_and_disarm(40.0)]
    return Scenario(
        name="hover",
        description="takeoff, VTOL hover with yaw inputs, landing",
        duration_s=60.0,
        actions=tuple(actions),
        expected_states=(S.DISARMED, S.ARMED, S.ROTOR_SPIN_UP, S.VTOL, S.ARMED, S.DISARMED),
    )


def trimmed_forward() -> Scenario:
    """Beyond the paper: open air, accelerate to the wing's trim speed, FC2 in FW, quads off.

    Flown as a test pilot would in open air: climb to about 10 m first, since PX4's own VTOL transitions
    hold vertical speed, not altitude (FlightTaskTransition), and drift by metres at 20 m/s."""
    actions = [
        *_takeoff_and_hover(0.0),
        Action.at(26.0, climb_stick=0.5),  # 1.5 m/s (MPC_Z_VEL_MAX_UP 3 m/s) for 6 s: to about 10 m
        Action.at(32.0, climb_stick=0.0),
        Action.at(36.0, mode=Command.FORWARD_FLIGHT),
        # the pilot opens the pusher gradually while FC2 still flies MC (it holds 3 m/s^2), then fully
        Action.at(44.0, vx_stick=1.0, thrust=0.3),
        Action.at(46.0, thrust=0.5),
        Action.at(48.0, thrust=0.7),
        Action.at(50.0, thrust=1.0),
        Action.at(76.0, vx_stick=0.0, thrust=0.0),
        Action.at(96.0, mode=Command.VTOL),
        Action.at(108.0, climb_stick=-0.6),  # 0.9 m/s down (MPC_Z_VEL_MAX_DN 1.5 m/s) for 9 s
        Action.at(117.0, climb_stick=0.0),
        *_land_and_disarm(120.0),
    ]
    return Scenario(
        name="trimmed-forward",
        description="open air: climb to about 10 m, forward flight up to the wing's trim speed (about 20 m/s) "
        "with FC2 in FW and the quads off, then back to VTOL and land",
        duration_s=143.0,
        actions=tuple(actions),
        must_visit=(S.VTOL, S.FORWARD_FLIGHT, S.VTOL_INITIATION, S.VTOL),
        open_air=True,
        require_fw_s=10.0,
        # open air, not the room: and the plant has no lateral-directional aerodynamics in FW (no weathercock,
        # no roll or yaw control: sim/README.md, "Limits"), so the room's CG offset would yaw it away there
        profile="ideal",
    )


# --- bounds (sim/verdicts.py): each with why it is what it is ---------------------------------------------------
CONTROL = (
    Bound("max_yaw_error_rad", 0.5, "no loss of yaw control (the report's control bound), through the fault"),
    Bound("max_altitude_error_m", 0.5, "no loss of altitude control, through the fault"),
    Bound("ends_safe", 1.0, "ends disarmed on the ground or with the daemon back in control", at_least=True),
)
DAEMON_OUTAGE = (
    Bound("restarts", 1.0, "one fault, one restart: systemd restarts the daemon once", at_least=True),
    Bound("supervisor_gave_up", 0.0, "systemd must not give up on the unit"),
    Bound(
        "uncontrolled_excursion_m",
        0.3,
        "FC2 holds position on its own while FC1 keeps its latched values: the vehicle must stay within 0.3 m",
    ),
    Bound(
        "uncontrolled_yaw_excursion_rad",
        0.5,
        "yaw must not be lost while the daemon is away (the rotor's latched torque roughly balances its drag)",
    ),
)
#: daemon-crash: RestartSec 0.2 s + the restart (the charged budget, sim/supervisor.py RestartBudget: 1.86 s, the
#: 2-core dev machine's before the stability cache; paced runs there now take 0.3-0.5 s) + the daemon's first
#: actuator ticks = about 2.1 s charged (tests/sim/test_sim_restart.py); 3 s leaves 0.9 s for a slower machine,
#: and a restart of 3 s fails it. (On the rig the figure to hold is the Pi's restart: the timing bench.)
CRASH_UNCONTROLLED_S = 3.0
#: daemon-hang: up to WatchdogSec (2 s) from the hang to the kill (the last WATCHDOG=1 is at most half the
#: interval before it), then what a crash costs.
HANG_UNCONTROLLED_S = 2.0 + CRASH_UNCONTROLLED_S
#: gust: the horizontal distance from FC2's position setpoint, airborne, from the gust on (sim/plant_config.py:
#: a 3 m/s headwind rising to 6 m/s with 1 m/s across, turbulence 0.5 m/s). PX4's position loop at its defaults
#: (MPC_XY_P 0.95, MPC_XY_VEL_P_ACC 1.8) held it within 0.94-1.14 m over seeds 1-9 under `room` (2026-12-18); 1.5 m
#: keeps a vehicle hovering at the room's centre well inside the rig's geofence (+-4 m, examples/onboard.toml), and
#: a position loop about a fifth as stiff (MPC_XY_P 0.2, MPC_XY_VEL_P_ACC 0.6: 3.8 m) fails it
#: (tests/sim/test_sim_broken_systems.py).
GUST_POSITION_ERROR_M = 1.5
#: mocap-dropout: from the occlusion to the stop's abort (ROTOR_ACCELERATION). The relay calls mocap lost after
#: [mocap] timeout_s without a valid pose (0.2 s; at most 0.4 s, PX4's own fusion timeout), the WiFi link's last
#: frames and a tick later: 0.32-0.33 s at seeds 1-3 (0.43 s with timeout_s 0.4). A daemon deaf to the loss stops
#: the rotor blind until its stall detector gives up, 2.2 s after the fault (tests/sim/test_sim_broken_deaf.py).
DROPOUT_ABORT_S = 1.0
#: fc1-link-loss: from the link's loss to the stop's abort. FC1 is lost after [fc1] heartbeat_timeout_s without
#: its HEARTBEAT (1.5 s at most): 1.03 s at seeds 1-2. A daemon deaf to the loss aborts on its stall detector,
#: 3.0 s after the fault (tests/sim/test_sim_broken_deaf.py).
FC1_LOSS_ABORT_S = 2.0
#: fc2-link-loss: from the link's loss to the rotor driven up again (the stop's abort acting on it; the record's
#: state lags while FC2's link is down, so the rotor's own speed is what is bounded). The daemon hears RC lost
#: ([rc] timeout) and FC2 lost (heartbeat_timeout_s) through that link: the rotor rises again 1.1 s after the loss at
#: seed 1. A daemon deaf to both stops the rotor blind, flies forward without FC2 and the pilot, and drives the
#: rotor up only at the pilot's backward transition, 32 s later (tests/sim/test_sim_broken_deaf.py).
FC2_LOSS_SPINUP_S = 2.0


def _fault(
    name: str,
    t_s: float,
    final: FlightState | None,
    must_visit: tuple[FlightState, ...],
    *,
    duration_s: float | None = None,
    obeys_flip: bool = True,
    pilot_delay_s: float = 0.0,
    bounds: tuple[Bound, ...] = CONTROL,
    max_restarts: int = 0,
    never_visit: tuple[FlightState, ...] = (),
) -> Callable[[], Scenario]:
    def make() -> Scenario:
        base = bidirectional()
        actions = tuple(Action(a.t_s + pilot_delay_s, a.changes) for a in base.actions)
        return Scenario(
            name=name,
            description=f"the bidirectional flight with fault {name!r} at {t_s:.0f} s",
            duration_s=base.duration_s + pilot_delay_s,
            actions=actions,
            must_visit=must_visit,
            never_visit=never_visit,
            final_state=final,
            faults=(FaultSpec(name, t_s, duration_s),),
            pilot_obeys_flip=obeys_flip,
            bounds=bounds,
            max_restarts=max_restarts,
        )

    return make


def kill() -> Scenario:
    """The pilot's kill switch in hover: every motor stops (PX4's own kill on both boards, the daemon's KILL
    with its force-disarm), the vehicle drops to the table or floor and ends disarmed."""
    actions = [
        *_takeoff_and_hover(0.0),
        Action.at(26.0, kill=True),
        Action.at(31.0, kill=False, arm=False, mode=Command.NULL, climb_stick=-1.0),
    ]
    return Scenario(
        name="kill",
        description="takeoff, VTOL hover with yaw inputs, the pilot's kill switch at 26 s",
        duration_s=36.0,
        actions=tuple(actions),
        must_visit=(S.VTOL, S.KILL),
        final_state=S.DISARMED,
        bounds=(
            Bound(
                "kill_to_motors_off_s",
                0.3,
                "one RC frame (FC2 streams RC_CHANNELS at 20 Hz; PX4's own kill acts on the receiver's frame), a "
                "tick, and the motors' 40 ms lag down to 2 % (0.16 s)",
            ),
            Bound("ends_safe", 1.0, "ends disarmed on the ground", at_least=True),
        ),
    )


#: a fault the forward transition must abort: the vehicle never reaches forward flight (SPEC section 4: each
#: transitional state aborts back towards VTOL, and an aborted transition is not retried until the pilot moves the
#: mode switch). The abort's states alone cannot say it: the pilot's backward transition visits them later.
_NO_FORWARD = (S.FORWARD_FLIGHT,)
#: a fault in the middle of the rotor's stop (41.5 s: ROTOR_DECELERATION runs from ~40.7 s to ~43.3 s) that must
#: abort it: the stop, then the re-acceleration and VTOL
_STOP_ABORTED = (S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, S.VTOL)
#: a fault in the wing's flip or latch: forward flight initiation, then its abort
_INITIATION_ABORTED = (S.FORWARD_FLIGHT_INITIATION, S.VTOL_INITIATION)


def _aborting(name: str, final: FlightState, must_visit: tuple[FlightState, ...]) -> Callable[[], Scenario]:
    """A fault at 39 s, just before the forward transition, that must abort it (``_NO_FORWARD``)."""
    return _fault(name, 39.0, final, must_visit, never_visit=_NO_FORWARD)


def _stop_aborted(name: str, final: FlightState | None, duration_s: float, *bounds: Bound) -> Callable[[], Scenario]:
    """A fault at 41.5 s, in the middle of the rotor's stop, lasting ``duration_s``, that must abort the stop
    (``_STOP_ABORTED``, ``_NO_FORWARD``), judged on ``CONTROL`` and ``bounds``."""
    return _fault(
        name,
        41.5,
        final,
        _STOP_ABORTED,
        duration_s=duration_s,
        never_visit=_NO_FORWARD,
        bounds=(*CONTROL, *bounds),
    )


SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "bidirectional": bidirectional,
    "hover": hover,
    "trimmed-forward": trimmed_forward,
    # One scenario per fault, each ending in the safe state SPEC section 4 names.
    # the rotor cannot brake: the deceleration times out and aborts back to VTOL; after landing it only
    # coasts down on drag, so the vehicle stays ARMED (disarm waits for a stopped rotor, SPEC section 4)
    "rotor-fails-to-stop": _aborting(
        "rotor-fails-to-stop", S.ARMED, (S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, S.VTOL)
    ),
    # the wing does not latch (or flip): forward flight initiation must abort to VTOL_INITIATION, never go on to
    # forward flight on an unlatched wing (a latch check that took 175 deg for 190 did: tests/sim/
    # test_sim_broken_latch.py)
    "latch-fails": _aborting("latch-fails", S.DISARMED, _INITIATION_ABORTED),
    "flip-not-done": _aborting("flip-not-done", S.DISARMED, _INITIATION_ABORTED),
    "cb-esc-dead": _fault("cb-esc-dead", 30.0, None, (S.VTOL,)),
    "cb-tilt-stuck": _aborting("cb-tilt-stuck", S.DISARMED, (S.DECELERATION_PREPARATION, S.ROTOR_ACCELERATION, S.VTOL)),
    "cop-rail-stall": _fault("cop-rail-stall", 39.0, S.DISARMED, _INITIATION_ABORTED),
    # occluded for 1 s in the middle of the rotor's stop: the rotor's angle is unknown, so the stop must abort
    # (SPEC section 4: ROTOR_DECELERATION, mocap lost -> ROTOR_ACCELERATION) and the vehicle go back to VTOL; a
    # daemon that stopped the rotor blind would reach FORWARD_FLIGHT_INITIATION instead
    "mocap-dropout": _stop_aborted(
        "mocap-dropout",
        S.DISARMED,
        1.0,
        Bound("fault_to_state_s", DROPOUT_ABORT_S, "see sim/scenarios.py DROPOUT_ABORT_S", state="ROTOR_ACCELERATION"),
    ),
    "mocap-jump": _fault(
        "mocap-jump",
        41.5,
        S.DISARMED,
        (S.DECELERATION_PREPARATION,),
        bounds=(
            *CONTROL,
            Bound(
                "fault_excursion_m",
                0.25,
                "the body's re-definition moves the mocap frame, not the vehicle: half the 0.5 m jump, so a system "
                "that flies the jump (a hold or setpoint left in the old frame) fails",
            ),
        ),
    ),
    # a link lost in the middle of the rotor's stop aborts it (SPEC section 4: link lost -> ROTOR_ACCELERATION)
    "fc1-link-loss": _stop_aborted(
        "fc1-link-loss",
        None,
        3.0,
        Bound(
            "fault_to_state_s", FC1_LOSS_ABORT_S, "see sim/scenarios.py FC1_LOSS_ABORT_S", state="ROTOR_ACCELERATION"
        ),
        Bound(
            "uncontrolled_s",
            4.5,
            "the link is down 3 s; control must reach FC1 within 1.5 s of its return (the daemon reopens a failed "
            "link after [fc1] reconnect_s, 1 s by default)",
        ),
    ),
    # (the record's state is the daemon's as FC2 hears it: during FC2's outage it shows the abort when the link
    # returns, 3.5 s after the fault; the daemon aborted on the RC lost, which comes through FC2: its own events.
    # The pilot's backward transition visits the same states later, so the rotor's speed bounds the abort's time)
    "fc2-link-loss": _stop_aborted(
        "fc2-link-loss",
        None,
        3.0,
        Bound("fault_to_rotor_spinup_s", FC2_LOSS_SPINUP_S, "see sim/scenarios.py FC2_LOSS_SPINUP_S"),
    ),
    "fc1-reboot": _fault(
        "fc1-reboot",
        30.0,
        None,
        (S.VTOL,),
        bounds=(
            *CONTROL,
            Bound("uncontrolled_s", 4.0, "FC1 is silent for its 3 s reboot; control must be back within 1 s of it"),
        ),
    ),
    # FC2 flies the quads: rebooting it in the air drops the vehicle (as a real PX4 would). The scenario
    # reboots it on the ground before arming (the pilot waits for the boards, 5 s later than usual), where the
    # daemon must wait for it, send the origin again once its EKF navigates, and then fly the whole flight.
    "fc2-reboot": _fault("fc2-reboot", 1.0, S.DISARMED, tuple(PAPER_ORDER[1:]), pilot_delay_s=5.0),
    "daemon-crash": _fault(
        "daemon-crash",
        30.0,
        S.DISARMED,
        (S.VTOL, S.FORWARD_FLIGHT),
        bounds=(
            *CONTROL,
            *DAEMON_OUTAGE,
            Bound("uncontrolled_s", CRASH_UNCONTROLLED_S, "see sim/scenarios.py CRASH_UNCONTROLLED_S"),
        ),
        max_restarts=1,
    ),
    "daemon-hang": _fault(
        "daemon-hang",
        30.0,
        S.DISARMED,
        (S.VTOL, S.FORWARD_FLIGHT),
        bounds=(
            *CONTROL,
            *DAEMON_OUTAGE,
            Bound("uncontrolled_s", HANG_UNCONTROLLED_S, "see sim/scenarios.py HANG_UNCONTROLLED_S"),
        ),
        max_restarts=1,
    ),
    "gust": _fault(
        "gust",
        20.0,
        S.DISARMED,
        tuple(PAPER_ORDER[1:]),
        bounds=(
            *CONTROL,
            Bound(
                "max_position_error_m",
                GUST_POSITION_ERROR_M,
                "see sim/scenarios.py GUST_POSITION_ERROR_M",
            ),
        ),
    ),
    "yaw-load": _fault("yaw-load", 26.0, S.DISARMED, tuple(PAPER_ORDER[1:]), duration_s=10.0),
    "kill": kill,
}
