"""One run's flight logs: the tlog, the raw input log and the event log, opened and closed together.

``attach_logs(daemon, config_path)`` is what ``spero-onboard run`` calls: it opens a new run directory
under ``[daemon] log_dir``, sets ``daemon.frame_log`` (the tlog, called by both FC links for every
frame in and out) and ``daemon.core.recorder`` (the raw input log + events), and returns the
``FlightLogs``; close it (``with``) when the daemon returns, so everything is flushed and fsynced.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Self

from spero_onboard.app.ports import StorageStatus
from spero_onboard.config.schema import Config
from spero_onboard.core.messages import Event, ModeOutput
from spero_onboard.logs.events import URGENT, EventLogWriter
from spero_onboard.logs.files import LogLimits, enforce_cap, new_run_dir
from spero_onboard.logs.rawlog import RawLogWriter
from spero_onboard.logs.tlog import TlogWriter
from spero_onboard.provenance import provenance

if TYPE_CHECKING:
    from spero_onboard.app.daemon import Daemon


@dataclass(frozen=True, slots=True)
class RunInfo:
    """What the raw log's header records about the run (see rawlog.py)."""

    software_version: str
    config_hash: str
    config_text: str
    config_path: str
    fc1_params_text: str
    fc2_params_text: str
    state_file_text: str | None  # the persisted last state as the daemon read it at start; None = no file
    start_ns: int  # DaemonCore.start_ns
    dry_run: bool
    ground: bool  # a ground link is configured
    git_commit: str | None = None  # the checkout's commit when run from one (spero_onboard.provenance)

    def header(self) -> dict[str, Any]:
        return {
            "software_version": self.software_version,
            "git_commit": self.git_commit,
            "config_hash": self.config_hash,
            "config_text": self.config_text,
            "config_path": self.config_path,
            "fc1_params_text": self.fc1_params_text,
            "fc2_params_text": self.fc2_params_text,
            "state_file_text": self.state_file_text,
            "start_ns": self.start_ns,
            "dry_run": self.dry_run,
            "ground": self.ground,
        }


def run_info(
    cfg: Config, config_path: str | Path, *, version: str, config_hash: str, start_ns: int, dry_run: bool
) -> RunInfo:
    """Read what the header needs (the config file, both parameter files, the state file) and where the run
    came from (``spero_onboard.provenance``: the package version, the git commit of a checkout)."""
    prov = provenance(config_hash)
    state_path = Path(cfg.daemon.state_file) if cfg.daemon.state_file else None
    state_text = state_path.read_text() if state_path is not None and state_path.is_file() else None
    return RunInfo(
        software_version=version,
        config_hash=config_hash,
        config_text=Path(config_path).read_text(),
        config_path=str(config_path),
        fc1_params_text=cfg.px4.param_file(1).read_text(),
        fc2_params_text=cfg.px4.param_file(2).read_text(),
        state_file_text=state_text,
        start_ns=start_ns,
        dry_run=dry_run,
        ground=cfg.ground is not None,
        git_commit=prov["git_commit"],
    )


#: the kinds ``FlightLogs._record`` only hands to the raw log (the frames, the mocap datagrams, the inputs: ~7 of a
#: tick's ~9 items); every other kind goes through ``_record``
_RAW_ONLY = frozenset({"fc1", "fc2", "mocap_datagram", "mocap", "inputs", "ground"})


class FlightLogs:
    """The three logs of one run. ``frame_log`` is the links' FrameLog; ``record`` is the core's InputRecorder.

    ``deferred = True`` (the daemon sets it in lockstep): ``record`` and the frame log only queue what
    they are given, and ``write_deferred()`` writes it all, in the same order, once the tick has answered;
    so the sim does not wait for the logs. ``flush`` and ``close`` write what is queued first."""

    def __init__(
        self, log_dir: Path, info: RunInfo, *, clock_now_ns: int, wall_now_ns: int, limits: LogLimits | None = None
    ) -> None:
        self.log_dir = log_dir
        self.limits = limits or LogLimits()
        self.info = info
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(wall_now_ns / 1e9))
        self.run_dir = new_run_dir(log_dir, stamp)
        #: daemon clock + epoch_offset_ns = Unix ns (tlog stamps, event times)
        self.epoch_offset_ns = wall_now_ns - clock_now_ns
        lim = self.limits
        self.tlog = TlogWriter(
            self.run_dir,
            epoch_offset_ns=self.epoch_offset_ns,
            max_file_bytes=lim.max_file_bytes,
            flush_interval_ns=lim.flush_interval_ns,
            on_rotate=self.enforce_cap,
        )
        self.raw = RawLogWriter(
            self.run_dir,
            info.header(),
            max_file_bytes=lim.max_file_bytes,
            flush_interval_ns=lim.flush_interval_ns,
            on_rotate=self.enforce_cap,
        )
        head = {
            "software_version": info.software_version,
            "git_commit": info.git_commit,
            "config_hash": info.config_hash,
            "run": self.run_dir.name,
            "t": wall_now_ns / 1e9,
        }
        self.events = EventLogWriter(
            self.run_dir,
            head,
            epoch_offset_ns=self.epoch_offset_ns,
            max_file_bytes=lim.max_file_bytes,
            flush_interval_ns=lim.flush_interval_ns,
            on_rotate=self.enforce_cap,
        )
        self.state = "SETTLING"
        self.deleted: list[Path] = []
        self.closed = False
        self._deferred = False
        self._pending: list[tuple[str, int, object]] = []
        self.enforce_cap()

    @property
    def frame_log(self) -> TlogWriter:
        return self.tlog

    @property
    def deferred(self) -> bool:
        return self._deferred

    @deferred.setter
    def deferred(self, on: bool) -> None:
        if not on:
            self.write_deferred()
        self._deferred = on
        self.tlog.deferred = on

    def enforce_cap(self) -> None:
        keep = [w.path for w in self._writers()]
        reserve = len(keep) * self.limits.max_file_bytes
        self.deleted += enforce_cap(self.log_dir, self.limits.max_total_bytes, keep, reserve)

    def _writers(self) -> tuple[TlogWriter, RawLogWriter, EventLogWriter]:
        return (self.tlog, self.raw, self.events)

    # --- InputRecorder ---------------------------------------------------------------------------
    def record(self, kind: str, t_ns: int, item: object) -> None:
        if self._deferred:
            self._pending.append((kind, t_ns, item))
            return
        self._record(kind, t_ns, item)

    def write_deferred(self) -> None:
        """Write what was queued while ``deferred`` (the tlog's frames, then the core's records)."""
        self.tlog.write_deferred()
        pending, self._pending = self._pending, []
        raw = self.raw.record
        for kind, t_ns, item in pending:  # ``_record`` for each, the raw log's own kinds without the extra call
            if kind in _RAW_ONLY:
                raw(kind, t_ns, item)
            else:
                self._record(kind, t_ns, item)

    def _record(self, kind: str, t_ns: int, item: object) -> None:
        self.raw.record(kind, t_ns, item)
        if kind == "tick":
            self.tlog.maybe_flush(t_ns)
        elif kind == "event" and isinstance(item, Event):
            self.events.event(t_ns, item.severity, item.text, self.state)
            if item.severity in URGENT:
                self.flush()
        elif kind == "dry_run_actuators" and isinstance(item, tuple):
            self.events.dry_run_actuators(t_ns, item)
        elif kind == "output" and isinstance(item, ModeOutput):
            name = item.state.name
            if name != self.state:
                self.events.state_change(t_ns, self.state, name, item.reason)
                self.state = name
                if name == "KILL":
                    self.flush()

    def storage_status(self) -> StorageStatus:
        """Whether the three logs are being written (app/ports.py ``StorageHealth``): a full disk shows here."""
        files = [w.file for w in self._writers()]
        failing = [f for f in files if f.failing]
        return StorageStatus(
            ok=not failing,
            write_errors=sum(f.write_errors for f in files),
            lost_records=sum(f.lost_records for f in files),
            last_error=(failing[0] if failing else max(files, key=lambda f: f.write_errors)).last_error,
        )

    def flush(self) -> None:
        if self._pending:
            self.write_deferred()
        for w in self._writers():
            w.flush()

    def close(self) -> None:
        if not self.closed:
            self.write_deferred()
            for w in self._writers():
                w.close()
            self.closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def attach_logs(daemon: Daemon, config_path: str | Path, limits: LogLimits | None = None) -> FlightLogs:
    """Open this run's logs under ``[daemon] log_dir`` and hook them into ``daemon`` (before ``run()``)."""
    core = daemon.core
    info = run_info(
        daemon.cfg,
        config_path,
        version=core.version,
        config_hash=core.config_hash,
        start_ns=core.start_ns,
        dry_run=core.dry_run,
    )
    logs = FlightLogs(
        Path(daemon.cfg.daemon.log_dir),
        info,
        clock_now_ns=daemon.clock.monotonic_ns(),
        wall_now_ns=time.time_ns(),
        limits=limits,
    )
    for t_ns, ev in list(core.event_log):  # said while the core was built, before the logs existed
        logs.events.event(t_ns, ev.severity, ev.text, logs.state)
    daemon.frame_log = logs.tlog
    daemon.recorder = logs
    core.recorder = logs
    return logs
