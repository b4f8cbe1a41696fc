"""What a simulated flight records, one row per daemon tick, and the events around it."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from spero_onboard.core.states import FlightState

_T = TypeVar("_T")

#: Columns of the per-tick trace, in order. Units and frames are in the names.
COLUMNS: tuple[str, ...] = (
    "t_s",
    "state",  # the daemon's state number (companion heartbeat custom_mode); -1 before the first
    "x_m",
    "y_m",
    "z_m",  # true position, NED (room x = north), z down
    "roll_rad",
    "pitch_rad",
    "yaw_rad",  # true attitude (ZYX Euler of FRD in NED)
    "sp_x_m",
    "sp_y_m",
    "sp_z_m",  # FC2's position setpoint (what the pilot commanded)
    "sp_roll_rad",
    "sp_pitch_rad",
    "sp_yaw_rad",  # FC2's attitude setpoint
    "rotor_speed_rad_s",
    "rotor_angle_rad",
    "cb_tilt_left_deg",
    "cb_tilt_right_deg",
    "cb_thrust_left_n",
    "cb_thrust_right_n",
    "cop_rail_m",
    "wing_flip_deg",
    "wing_latched",
    "quad_thrust_total_n",
    "airspeed_m_s",
    "landed",
    "vtol_state",
    "climb_stick",  # the pilot's throttle stick (0 = hold altitude): marks the takeoff and landing phases
    "vx_m_s",
    "vy_m_s",
    "vz_m_s",  # true velocity, NED
    "est_x_m",
    "est_y_m",
    "est_z_m",  # FC2's estimate (LOCAL_POSITION_NED) in the world frame: its origin-before-fusion z offset taken out
    "est_vx_m_s",
    "est_vy_m_s",
    "est_vz_m_s",
    "est_roll_rad",
    "est_pitch_rad",
    "est_yaw_rad",  # FC2's estimated attitude (ATTITUDE)
    "est_xy_valid",  # 1.0 while FC2's local position is valid (fusing or dead-reckoning within EKF2_NOAID_TOUT)
    # the pose as the mocap captured it (the body object, noise and marker lever arm included; NaN when occluded):
    # what the paper's error figure measures against the pilot's command
    "mocap_x_m",
    "mocap_y_m",
    "mocap_z_m",
    "mocap_roll_rad",
    "mocap_pitch_rad",
    "mocap_yaw_rad",
    "fc1_actuator_updates",  # DO_SET_ACTUATOR commands FC1 has applied so far: the daemon's control reaching it
    "kill_switch",  # the pilot's kill switch (1 = engaged)
    "rotor_torque_n_m",  # the main rotor motor's torque (true)
    "quad_yaw_torque_n_m",  # the quads' yaw moment (FC2's yaw control, the paper's "assist")
    "cb_yaw_torque_n_m",  # the counterbalances' yaw torque (the daemon's yaw control)
    # the quads' yaw moment as FC2 commands it (its throttles on nominal motors: the room's motor mismatch, which
    # no controller asks for, left out): FC2's MC yaw loop's share
    "quad_yaw_cmd_n_m",
)


@dataclass
class SimRecord:
    scenario: str
    seed: int
    rows: list[tuple[float, ...]] = field(default_factory=list)
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (t_s, source, text)
    faults: list[dict[str, object]] = field(default_factory=list)
    wall_time_s: float = 0.0
    daemon_restarts: int = 0
    realtime_paced_s: float = 0.0
    command_delay_ticks: int = 1  # lockstep: ticks between a daemon command's computation and its effect
    profile: dict[str, object] = field(default_factory=dict)  # the world flown (sim/profiles.py summary)
    supervisor: dict[str, object] = field(default_factory=dict)  # systemd's view (sim/supervisor.py summary)
    mocap_link: dict[str, int] = field(default_factory=dict)  # the mocap link's counters
    outage: str = "paced"  # how a daemon outage was timed: "paced" (real time) or "charged" (restart budget)
    restart_budget: dict[str, float] = field(default_factory=dict)  # outage="charged": the budget per phase
    config_hash: str = ""  # sha256 of the daemon's config file as the sim wrote it for this flight
    # column()'s: (the rows they are of, their length then, the columns); never set from outside
    _column_cache: tuple[object, int, dict[str, Any]] = field(
        default=(None, -1, {}), init=False, repr=False, compare=False
    )

    def _cache(self) -> dict[str, Any]:
        """What ``column`` and ``derived`` keep: the dict of the rows as they are now (the same list, the same
        length), a new one when they are not (rows are only appended, or the list replaced: a row replaced in
        place would not be seen)."""
        rows = self.rows
        cache = self._column_cache
        if cache[0] is not rows or cache[1] != len(rows):
            cache = self._column_cache = (rows, len(rows), {})  # a new dict: a copy of the record keeps its own
        return cache[2]

    def column(self, name: str) -> list[float]:
        """One column of ``rows`` (a new list each call). The report and the verdicts ask for the same columns
        many times (~1 s of a flight's report): each is taken from the rows once while ``rows`` is the same list
        of the same length, then copied."""
        cache = self._cache()
        col = cache.get(name)
        if col is None:
            i = COLUMNS.index(name)
            col = cache[name] = [r[i] for r in self.rows]
        return list(col)

    def derived(self, key: str, make: Callable[[], _T]) -> _T:
        """``make()``, a value computed from the rows, kept as the columns are (``_cache``) under ``key``: the
        report asks for the flight's phases and its state sequence a dozen times (~0.5 s of a flight's report).
        The value is shared: callers copy what they would change."""
        cache = self._cache()
        slot = "derived:" + key  # column names never start with it
        if slot in cache:
            return cache[slot]  # type: ignore[no-any-return]
        value = cache[slot] = make()
        return value

    def state_sequence(self) -> list[tuple[FlightState, float, float]]:
        """(state, t_enter_s, t_exit_s) for every state entered, in order (a new list each call, computed once
        while the rows are the same: ``derived``)."""
        return list(self.derived("state_sequence", self._state_sequence))

    def _state_sequence(self) -> list[tuple[FlightState, float, float]]:
        out: list[tuple[FlightState, float, float]] = []
        ts = self.column("t_s")
        raw: float | None = None
        state = FlightState.DISARMED
        for t, s in zip(ts, self.column("state"), strict=True):
            if s < 0:
                continue
            if s != raw:  # FlightState(int(s)) once per run of the same number (~1 us a call on 3.11)
                raw = s
                state = FlightState(int(s))
            if not out or out[-1][0] != state:
                if out:
                    out[-1] = (out[-1][0], out[-1][1], t)
                out.append((state, t, math.nan))
        if out:
            out[-1] = (out[-1][0], out[-1][1], ts[-1])
        return out

    def save_trace(self, path: Path) -> None:
        """A compact JSON trace (columns + rows) that `spero-onboard plot DIR` reads back."""
        data = {
            "columns": list(COLUMNS),
            "rows": self.rows,
            "events": self.events,
            "scenario": self.scenario,
            "seed": self.seed,
            "faults": self.faults,
            "command_delay_ticks": self.command_delay_ticks,
            "profile": self.profile,
            "supervisor": self.supervisor,
        }
        path.write_text(json.dumps(data, separators=(",", ":")))

    @staticmethod
    def load_trace(path: Path) -> SimRecord:
        data = json.loads(path.read_text())
        if list(data["columns"]) != list(COLUMNS):
            raise ValueError(f"{path}: trace columns differ from this version's; re-run the sim")
        rec = SimRecord(scenario=str(data["scenario"]), seed=int(data["seed"]))
        rec.rows = [tuple(float(v) for v in r) for r in data["rows"]]
        rec.events = [(float(t), str(s), str(x)) for t, s, x in data["events"]]
        rec.faults = list(data.get("faults", []))
        rec.command_delay_ticks = int(data.get("command_delay_ticks", 0))  # traces before it existed: 0
        rec.profile = dict(data.get("profile", {}))
        rec.supervisor = dict(data.get("supervisor", {}))
        return rec


def asdict_safe(obj: object) -> dict[str, object]:
    return asdict(obj)  # type: ignore[call-overload, no-any-return]
