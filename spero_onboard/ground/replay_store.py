"""The ground link's replay high-water marks on disk: the newest nonce accepted per key id, so a command
recorded before a restart is still refused after it (docs/ground.md, "Replay protection").

A small JSON file ``{"schema": 1, "high_water_ns": {"<key id>": <nonce>, ...}}``, replaced atomically
(written to a temporary file in the same directory, fsynced, renamed over the old one, the directory
fsynced), so a crash or a full disk leaves the old file or the new one, never half of one.

``load`` never raises: a missing file is a first start; an unreadable, oversized or corrupt one is named in
the answer (the link says so as an event and in health) and gives no marks. A corrupt file never opens the
door: the verifier's floor (the daemon's start time) still refuses every command sent before this start.
``save`` answers the error text when the file cannot be written (``""`` when it was).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from spero_onboard.ground.protocol import KEY_ID_RE

STORE_SCHEMA = 1
MAX_STORE_BYTES = 65536
MAX_SENDERS = 256


@dataclass(frozen=True, slots=True)
class Loaded:
    marks: dict[str, int]
    problem: str  # "" = read fine or first start; else what was wrong (the marks are then empty)
    first_start: bool = False


@dataclass(slots=True)
class ReplayStore:
    path: Path

    def load(self) -> Loaded:
        try:
            with self.path.open("rb") as f:
                data = f.read(MAX_STORE_BYTES + 1)
        except FileNotFoundError:
            return Loaded({}, "", first_start=True)
        except OSError as exc:
            return Loaded({}, f"{self.path}: cannot read the replay store: {exc.strerror or exc}")
        return parse_store(data, f"{self.path}: replay store")

    def save(self, marks: Mapping[str, int]) -> str:
        body = json.dumps({"schema": STORE_SCHEMA, "high_water_ns": dict(sorted(marks.items()))}).encode("utf-8")
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            try:
                view = memoryview(body)
                while view:
                    view = view[os.write(fd, view) :]
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, self.path)
            dir_fd = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
        except OSError as exc:
            return f"{self.path}: cannot write the replay store: {exc.strerror or exc}"
        return ""


def parse_store(data: bytes, where: str = "replay store") -> Loaded:
    """The marks in a store file's bytes. Never raises: a problem is named in ``Loaded.problem``."""
    if len(data) > MAX_STORE_BYTES:
        return Loaded({}, f"{where}: over {MAX_STORE_BYTES} bytes: corrupt")
    try:
        obj = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, RecursionError, ValueError) as exc:
        return Loaded({}, f"{where}: corrupt ({type(exc).__name__})")
    marks = obj.get("high_water_ns") if isinstance(obj, dict) else None
    if not isinstance(obj, dict) or obj.get("schema") != STORE_SCHEMA or not isinstance(marks, dict):
        return Loaded({}, f"{where}: corrupt (not a schema-{STORE_SCHEMA} object)")
    if len(marks) > MAX_SENDERS:
        return Loaded({}, f"{where}: corrupt ({len(marks)} senders)")
    out: dict[str, int] = {}
    for k, v in marks.items():
        if not KEY_ID_RE.fullmatch(k) or not isinstance(v, int) or isinstance(v, bool) or not 0 < v < 2**63:
            return Loaded({}, f"{where}: corrupt (entry {k[:32]!r})")
        out[k] = v
    return Loaded(out, "")
