"""COMMAND_LONG with ACK tracking and retry (pure: time passed in).

MAVLink's COMMAND_ACK names only the command id, so one command id is outstanding at a time per target:
a newer request for the same id replaces the old one (its params win). Each resend raises
``confirmation`` as the protocol asks. A command ends when it is acknowledged (any final result) or when
its retries run out.
"""

from __future__ import annotations

from dataclasses import dataclass

from spero_onboard.core.frozen import fast_init

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_RESULT_IN_PROGRESS = 5

RESULT_NAMES = {0: "accepted", 1: "temporarily rejected", 2: "denied", 3: "unsupported", 4: "failed", 5: "in progress"}


@fast_init
@dataclass(frozen=True, slots=True)
class CommandRequest:
    command: int
    params: tuple[float, float, float, float, float, float, float]
    confirmation: int = 0


@fast_init
@dataclass(frozen=True, slots=True)
class CommandOutcome:
    command: int
    result: int | None  # MAV_RESULT, or None when no ACK came after every retry
    attempts: int
    params: tuple[float, ...]

    @property
    def accepted(self) -> bool:
        return self.result == MAV_RESULT_ACCEPTED

    def describe(self) -> str:
        if self.result is None:
            return f"command {self.command}: no ACK after {self.attempts} attempts"
        return f"command {self.command}: {RESULT_NAMES.get(self.result, str(self.result))}"


@dataclass(slots=True)
class _Pending:
    params: tuple[float, float, float, float, float, float, float]
    attempts: int
    sent_s: float
    retries: int  # resends allowed after the first send (None ACK policy: fire and forget = -1)


class CommandTracker:
    """Which commands to (re)send now, and what became of them."""

    def __init__(self, retries: int, timeout_s: float) -> None:
        self.retries = retries
        self.timeout_s = timeout_s
        self._pending: dict[int, _Pending] = {}
        self.acked = 0
        self.timed_out = 0
        self.unexpected_acks = 0

    def submit(
        self, command: int, params: tuple[float, float, float, float, float, float, float], now_s: float
    ) -> CommandRequest:
        """Start (or replace) ``command``; returns the request to send now."""
        self._pending[command] = _Pending(params, 1, now_s, self.retries)
        return CommandRequest(command, params, 0)

    def pending(self, command: int) -> bool:
        return command in self._pending

    def pending_params(self, command: int) -> tuple[float, ...] | None:
        p = self._pending.get(command)
        return None if p is None else p.params

    def due(self, now_s: float) -> tuple[list[CommandRequest], list[CommandOutcome]]:
        """Resends due at ``now_s`` and the commands that gave up (no ACK after every retry)."""
        resend: list[CommandRequest] = []
        failed: list[CommandOutcome] = []
        for command, p in list(self._pending.items()):
            if now_s - p.sent_s < self.timeout_s:
                continue
            if p.attempts > p.retries:
                del self._pending[command]
                self.timed_out += 1
                failed.append(CommandOutcome(command, None, p.attempts, p.params))
                continue
            p.attempts += 1
            p.sent_s = now_s
            resend.append(CommandRequest(command, p.params, min(p.attempts - 1, 255)))
        return resend, failed

    def on_ack(self, command: int, result: int, now_s: float) -> CommandOutcome | None:
        """A COMMAND_ACK: the outcome when it ends a pending command, else None (IN_PROGRESS extends it)."""
        p = self._pending.get(command)
        if p is None:
            self.unexpected_acks += 1
            return None
        if result == MAV_RESULT_IN_PROGRESS:
            p.sent_s = now_s
            return None
        del self._pending[command]
        self.acked += 1
        return CommandOutcome(command, result, p.attempts, p.params)

    def cancel(self, command: int) -> None:
        self._pending.pop(command, None)
