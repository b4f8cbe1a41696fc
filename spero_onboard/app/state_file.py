"""The persisted last flight state, for a restart without harm (JSON, written atomically on change)."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from dataclasses import dataclass
from pathlib import Path

from spero_onboard.core.states import FlightState


@dataclass(frozen=True, slots=True)
class PersistedState:
    state: FlightState
    t_unix_s: float
    version: str


class StateFile:
    """Read/write ``[daemon] state_file``. Problems (unwritable directory, corrupt file, disk full) are counted
    and named (``failing``, ``last_error``), never raised. A write that fails removes the previous file (and
    its half-written temporary): a restart then finds no state rather than a stale one that lies."""

    def __init__(self, path: str) -> None:
        self.path = Path(path) if path else None
        self.write_errors = 0
        self.read_error = ""
        self.failing = False  # the last write failed
        self.last_error = ""

    def read(self) -> PersistedState | None:
        if self.path is None or not self.path.exists():
            return None
        try:
            obj = json.loads(self.path.read_text())
            return PersistedState(FlightState[str(obj["state"])], float(obj["t_unix_s"]), str(obj.get("version", "")))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            self.read_error = f"{self.path}: unreadable state file ({exc}); starting as if fresh"
            return None

    def write(self, state: FlightState, t_unix_s: float, version: str) -> bool:
        """Persist ``state`` atomically; False (counted, named, the stale file removed) when it cannot."""
        if self.path is None:
            return True
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps({"state": state.name, "t_unix_s": t_unix_s, "version": version}))
            os.replace(tmp, self.path)
        except OSError as exc:
            self.write_errors += 1
            self.failing = True
            self.last_error = f"{self.path}: cannot write {state.name}: {exc.strerror or exc}"
            for stale in (tmp, self.path):
                with contextlib.suppress(OSError):
                    stale.unlink()
            return False
        self.failing = False
        return True


class DaemonLock:
    """``<state_file>.lock``, held (flock) by a running daemon for its whole run, so an outside tool such as
    ``px4 check`` can tell that the daemon owns the boards' links. The kernel drops the lock with the process."""

    def __init__(self, state_file: str) -> None:
        self.path = Path(state_file + ".lock") if state_file else None
        self._fd: int | None = None

    def acquire(self) -> bool:
        """Take the lock (False: another process holds it, or the directory is not writable)."""
        if self.path is None:
            return False
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return False
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._fd = fd
        return True

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def holder(self) -> int | None:
        """The pid of the process holding the lock (0 if it cannot be read), None when nobody holds it."""
        if self.path is None or not self.path.exists():
            return None
        try:
            fd = os.open(self.path, os.O_RDONLY)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            text = self.path.read_text(errors="replace").strip()
            return int(text) if text.isdigit() else 0
        finally:
            os.close(fd)
        return None
