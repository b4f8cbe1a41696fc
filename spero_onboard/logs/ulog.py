"""The boards' own PX4 ULog files on the daemon's timeline (pyulog reads them).

A ULog stamps everything with the board's boot clock (``timestamp``, microseconds). The daemon's log
knows that clock too: every TIMESYNC request a board sends carries it (``ts1``), and the tlog stamps its
arrival on the daemon clock (``Flight.clocks``). PX4 logs its own view of the same exchange, the topic
``timesync_status`` (``estimated_offset``, microseconds, PX4's convention: the board clock minus the
companion's). So a board's ULog is put on the daemon's timeline with:

- the board's own ``estimated_offset`` when its ULog has ``timesync_status`` and it agrees with the tlog's
  within ``AGREE_NS``, else
- the tlog's offset for the boot the ULog covers (a reboot starts a new ULog and a new board clock); when the
  two disagree the merge says so (``BoardLog.notes``): the daemon's log is the reference timeline.

``merge_ulog(flight, "fc2", path)`` returns a ``BoardLog``: the topics the figures use, each field on the
flight's time axis (seconds since the daemon started).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from spero_onboard.logs.flight_data import Flight, FlightLogError, FloatArray

#: the topics the merged figure draws: the board's estimate, its setpoints, its outputs, the daemon's values
TOPICS = (
    "vehicle_local_position",
    "vehicle_local_position_setpoint",
    "vehicle_attitude_setpoint",
    "actuator_outputs",
    "timesync_status",
    "debug_key_value",
)
AGREE_NS = 20_000_000  # the board's estimate and the tlog's may differ by the one-way latency and filtering


@dataclass
class BoardLog:
    name: str
    path: Path
    offset_ns: int  # daemon clock = board clock + offset_ns
    offset_source: str
    topics: dict[str, dict[str, FloatArray]] = field(default_factory=dict)  # topic -> field -> values; "t_s"
    notes: list[str] = field(default_factory=list)


def merge_ulog(flight: Flight, board: str, path: Path) -> BoardLog:
    """Read ``path`` (board "fc1" or "fc2") and put it on ``flight``'s timeline (module docstring)."""
    from pyulog import ULog

    try:
        ulog = ULog(str(path), list(TOPICS))
    except Exception as exc:  # pyulog raises several kinds for a file that is not a ULog
        raise FlightLogError(f"{path}: not a readable ULog ({type(exc).__name__}: {exc})") from exc
    data: dict[str, dict[str, npt.NDArray[np.float64]]] = {}
    for d in ulog.data_list:
        if d.multi_id != 0 or d.name in data:
            continue
        data[d.name] = {k: np.asarray(v, dtype=np.float64) for k, v in d.data.items()}
    stamps = [v["timestamp"] for v in data.values() if len(v.get("timestamp", ()))]
    if not stamps:
        raise FlightLogError(f"{path}: no data of {', '.join(TOPICS)}")
    first = int(min(float(s[0]) for s in stamps)) * 1000
    last = int(max(float(s[-1]) for s in stamps)) * 1000
    clock = flight.clocks.get(board)
    notes: list[str] = []
    own: int | None = None
    ts = data.get("timesync_status")
    if ts is not None and len(ts.get("estimated_offset", ())):
        est = ts["estimated_offset"]
        est = est[est != 0]  # 0: not converged yet
        if len(est):
            own = -round(float(np.median(est)) * 1000)  # PX4: board - companion; here daemon - board
    tlog: int | None = None
    if clock is not None and clock.boots:
        tlog = clock.offset_ns(clock.boot_for(first, last, own))
    if own is not None and (tlog is None or abs(own - tlog) <= AGREE_NS):
        offset, source = own, f"{board}'s timesync_status.estimated_offset (its ulog)"
    elif tlog is not None:
        offset, source = tlog, f"the TIMESYNC requests {board} sent (the daemon's tlog)"
        if own is not None and clock is not None:
            # they disagree: the daemon's log is the reference; its boot is the one the ulog's time covers
            offset = clock.offset_ns(clock.boot_for(first, last))
            notes.append(
                f"{board}: its ulog's timesync offset ({own / 1e6:+.1f} ms) and the tlog's ({offset / 1e6:+.1f} ms) "
                f"differ by {abs(own - offset) / 1e6:.1f} ms: aligned on the tlog's; is the ulog from this flight?"
            )
    else:
        raise FlightLogError(
            f"{path}: no timesync_status in the ulog and no TIMESYNC from {board} in the daemon's tlog: "
            "cannot align the board's clock"
        )
    out = BoardLog(board, Path(path), offset, source, notes=notes)
    for name, fields in data.items():
        if "timestamp" not in fields:
            continue
        t = (fields["timestamp"] * 1000.0 + offset - flight.t0_ns) / 1e9
        out.topics[name] = {"t_s": t, **{k: v for k, v in fields.items() if k != "timestamp"}}
    return out
