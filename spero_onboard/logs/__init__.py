"""Flight logs (tlog, raw input log, events) and ``replay``; see README.md and docs/logs.md.

The replay names are loaded on first use (PEP 562), so the daemon's ``run`` never imports the replay.
"""

from typing import Any

from spero_onboard.logs.files import LogLimits
from spero_onboard.logs.flight import FlightLogs, RunInfo, attach_logs, run_info
from spero_onboard.logs.tlog import TlogWriter

_REPLAY = ("ReplayReport", "load_run", "replay_run")

__all__ = [
    "FlightLogs",
    "LogLimits",
    "ReplayReport",
    "RunInfo",
    "TlogWriter",
    "attach_logs",
    "load_run",
    "replay_run",
    "run_info",
]


def __getattr__(name: str) -> Any:
    if name in _REPLAY:
        from spero_onboard.logs import replay

        return getattr(replay, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
