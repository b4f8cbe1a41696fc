"""The structured event log: JSON lines, ``<run_dir>/events-NNN.jsonl``.

The first line of every segment is the head: ``{"kind": "head", "software_version", "git_commit", "config_hash",
"run", "segment", "t"}``. Then one line per event the core says (STATUSTEXT-worthy events, refusals,
warnings; ``"kind": "event"``) and one per flight-state change (``"kind": "state"``), each with ``t``
(Unix seconds, the same epoch mapping as the tlog), ``t_ns`` (the daemon clock), ``severity``,
``text`` and ``state`` (the flight state at that moment). Critical events are flushed at once. Under
``--dry-run`` also one ``{"kind": "dry_run_actuators", "t", "t_ns", "values"}`` per actuator cycle: the
six values (sets 1..6, null = NaN) the daemon would have sent to FC1.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from spero_onboard.logs.files import FlushTimer, SegmentedFile

URGENT = frozenset({"critical", "alert", "emergency"})


class EventLogWriter:
    def __init__(
        self,
        run_dir: Path,
        head: dict[str, Any],
        *,
        epoch_offset_ns: int,
        max_file_bytes: int,
        flush_interval_ns: int,
        on_rotate: Callable[[], None] | None = None,
    ) -> None:
        self.head = dict(head)
        self.epoch_offset_ns = epoch_offset_ns
        self.lines = 0
        self._timer = FlushTimer(flush_interval_ns)
        self.file = SegmentedFile(
            run_dir, "events", ".jsonl", max_file_bytes, head=self._segment_head, on_rotate=on_rotate
        )

    def _segment_head(self, segment: int) -> bytes:
        head = {"kind": "head", **self.head, "segment": segment}
        return (json.dumps(head, sort_keys=True) + "\n").encode()

    def _line(self, obj: dict[str, Any]) -> None:
        self.file.write((json.dumps(obj, sort_keys=True, allow_nan=False, default=str) + "\n").encode())
        self.lines += 1

    def event(self, t_ns: int, severity: str, text: str, state: str) -> None:
        self._line(
            {
                "kind": "event",
                "t": (t_ns + self.epoch_offset_ns) / 1e9,
                "t_ns": t_ns,
                "severity": severity,
                "text": text,
                "state": state,
            }
        )
        if severity in URGENT or self._timer.due(t_ns):
            self.flush()

    def state_change(self, t_ns: int, previous: str, state: str, reason: str) -> None:
        text = f"{previous} -> {state}" + (f": {reason}" if reason else "")
        severity = "critical" if state == "KILL" else "notice"
        self._line(
            {
                "kind": "state",
                "t": (t_ns + self.epoch_offset_ns) / 1e9,
                "t_ns": t_ns,
                "severity": severity,
                "text": text,
                "state": state,
                "previous": previous,
                "reason": reason,
            }
        )
        if severity in URGENT or self._timer.due(t_ns):
            self.flush()

    def dry_run_actuators(self, t_ns: int, values: tuple[float, ...]) -> None:
        """--dry-run: the six actuator values the daemon would have sent to FC1 (null = NaN, leave unchanged)."""
        self._line(
            {
                "kind": "dry_run_actuators",
                "t": (t_ns + self.epoch_offset_ns) / 1e9,
                "t_ns": t_ns,
                "values": [None if math.isnan(v) else v for v in values],
            }
        )
        if self._timer.due(t_ns):
            self.flush()

    def flush(self) -> None:
        self.file.flush()

    def close(self) -> None:
        self.file.close()

    @property
    def path(self) -> Path:
        return self.file.path
