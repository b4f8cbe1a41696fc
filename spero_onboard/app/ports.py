"""What the daemon core needs of the pieces it wires (each has a real implementation elsewhere and a
stand-in in tests): the relay, the flight-mode core, the input recorder and the state store."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from spero_onboard.core.messages import Event, ModeInputs, ModeOutput
from spero_onboard.core.states import FlightState
from spero_onboard.mocap.types import MocapSample
from spero_onboard.modes.core import ResumeObservation
from spero_onboard.relay.messages import BodyPose, MocapHealth, OdometryOut


class RelayPort(Protocol):
    """``spero_onboard.relay.MocapRelay``."""

    vehicle_jumps: int  # the vehicle's accepted pose jumps (re-definitions of the body) so far
    vehicle_jump_ned_m: tuple[float, float, float]  # the last one's step

    def ingest(self, samples: Sequence[MocapSample], now_ns: int) -> list[OdometryOut]: ...

    def health(self, now_ns: int, with_counters: bool = True) -> MocapHealth: ...

    def body(self, name: str) -> BodyPose | None: ...

    def vehicle(self) -> BodyPose | None: ...

    def drain_events(self) -> list[Event]: ...


class ModeCorePort(Protocol):
    """``spero_onboard.modes.core.FlightModeCore``: one ``step`` per tick; ``resume`` after a restart."""

    @property
    def state(self) -> FlightState: ...

    def step(self, inputs: ModeInputs, now_s: float) -> ModeOutput: ...

    def resume(self, observed: ResumeObservation, now_s: float) -> FlightState: ...


class InputRecorder(Protocol):
    """Raw input log hook (logs/ implements it for replay): every input the tick consumed, in order.

    ``kind`` is "tick" (first in every tick: the LoopHealth the tick sees), "mocap" (a MocapSample),
    "fc1"/"fc2" (a decoded MAVLink message), "ground" (a command), "inputs" (the ModeInputs given to the
    core), "output" (its ModeOutput), "event" (an Event the core says, also outside ticks) or, in dry run,
    "dry_run_actuators" (the six values that would have gone to FC1)."""

    def record(self, kind: str, t_ns: int, item: object) -> None: ...


class NullRecorder:
    def record(self, kind: str, t_ns: int, item: object) -> None:
        return None


@dataclass(frozen=True, slots=True)
class StorageStatus:
    """How writing to disk goes (the flight logs; a full disk, a file size limit)."""

    ok: bool  # the last write succeeded
    write_errors: int = 0
    lost_records: int = 0  # records dropped whole (a file never holds part of one)
    last_error: str = ""


@runtime_checkable
class StorageHealth(Protocol):
    """A recorder that reports its write failures (logs/ ``FlightLogs``); the core says them as events."""

    def storage_status(self) -> StorageStatus: ...
