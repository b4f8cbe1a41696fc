"""Flight logs (tlog, raw input log, events) and ``replay``; see README.md and docs/logs.md."""

from spero_onboard.logs.files import LogLimits
from spero_onboard.logs.flight import FlightLogs, RunInfo, attach_logs, run_info
from spero_onboard.logs.replay import ReplayReport, load_run, replay_run
from spero_onboard.logs.tlog import TlogWriter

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
