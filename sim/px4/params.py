"""PX4 parameter files (QGroundControl format) and the board's run-time parameter store.

File lines: ``sysid<TAB>compid<TAB>NAME<TAB>value<TAB>type`` where type is a MAV_PARAM_TYPE (6 = INT32,
9 = REAL32); ``#`` starts a comment. The store keeps the file's order (that order is the parameter index
of PARAM_REQUEST_READ / PARAM_VALUE) and survives a board reboot.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from spero_onboard.px4.metadata import lookup, reboot_required

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
_KNOWN_TYPES = frozenset({1, 2, 3, 4, 5, 6, 7, 8, 9})
_INT_TYPES = frozenset({1, 2, 3, 4, 5, 6, 7, 8})

REPO_PX4_DIR = Path(__file__).resolve().parents[2] / "px4"


class ParamFileError(ValueError):
    """A parameter file line that cannot be read; the message names the file and line."""


@dataclass(frozen=True, slots=True)
class ParamEntry:
    name: str
    value: float
    type_id: int  # MAV_PARAM_TYPE

    @property
    def is_int(self) -> bool:
        return self.type_id in _INT_TYPES


def parse_params_text(text: str, source: str = "<text>") -> list[ParamEntry]:
    """Parse a QGC parameter file's text. Raises ParamFileError naming ``source`` and the line number."""
    out: list[ParamEntry] = []
    seen: set[str] = set()
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.split()
        if len(fields) != 5:
            raise ParamFileError(f"{source}:{lineno}: expected 5 fields (sysid compid NAME value type), got {raw!r}")
        name = fields[2]
        if len(name) > 16:
            raise ParamFileError(f"{source}:{lineno}: parameter name {name!r} is longer than 16 characters")
        try:
            value = float(fields[3])
            type_id = int(fields[4])
        except ValueError as exc:
            raise ParamFileError(f"{source}:{lineno}: bad value or type in {raw!r}: {exc}") from exc
        if type_id not in _KNOWN_TYPES:
            raise ParamFileError(f"{source}:{lineno}: unknown MAV_PARAM_TYPE {type_id} for {name}")
        if not math.isfinite(value):
            raise ParamFileError(f"{source}:{lineno}: non-finite value for {name}")
        if name in seen:
            raise ParamFileError(f"{source}:{lineno}: duplicate parameter {name}")
        seen.add(name)
        out.append(ParamEntry(name, float(round(value)) if type_id in _INT_TYPES else value, type_id))
    return out


def load_params_file(path: str | Path) -> list[ParamEntry]:
    p = Path(path)
    return parse_params_text(p.read_text(encoding="utf-8"), str(p))


def default_params_path(board: str) -> Path:
    """``px4/fc1.params`` or ``px4/fc2.params`` in the repository."""
    return REPO_PX4_DIR / f"{board}.params"


def encode_bytewise(entry: ParamEntry) -> float:
    """PX4 sends integer parameters byte-wise (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE): the int32's
    bits reinterpreted as the float32 ``param_value``."""
    if entry.is_int:
        return float(struct.unpack("<f", struct.pack("<i", int(entry.value)))[0])
    return entry.value


def decode_bytewise(value: float, type_id: int) -> float:
    """The inverse of :func:`encode_bytewise` for a received PARAM_SET."""
    if type_id in _INT_TYPES:
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return value


class ParamStore:
    """Ordered name -> value store. Unknown names read as the caller's default (the board falls back and
    says so in its README); PARAM_SET of an unknown name is refused like PX4 does (no PARAM_VALUE).

    Reboot-required parameters (PX4's metadata marks them ``rebootRequired``: SYS_AUTOSTART, EKF2_HGT_REF,
    EKF2_MAG_TYPE, MAV_SYS_ID, MAV_1_*...) act as PX4's do: a PARAM_SET stores the new value (PARAM_VALUE
    reports it at once) while ``get`` keeps answering the value the board booted with, until
    ``apply_at_boot`` (the board's next boot). ``overrides`` given here are the values it boots with."""

    def __init__(self, entries: Iterable[ParamEntry], overrides: Mapping[str, float] | None = None) -> None:
        self._entries: list[ParamEntry] = list(entries)
        self.version = 0  # bumped on every change, so readers may cache derived values
        self._index: dict[str, int] = {e.name: i for i, e in enumerate(self._entries)}
        self._boot_values: dict[str, float] = {}  # reboot-required names set since boot: the value in force
        for name, value in (overrides or {}).items():
            if name in self._index:
                self.set(name, value)
            else:
                type_id = MAV_PARAM_TYPE_INT32 if float(value).is_integer() else MAV_PARAM_TYPE_REAL32
                self._index[name] = len(self._entries)
                self._entries.append(ParamEntry(name, float(value), type_id))
        self._boot_values.clear()

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def get(self, name: str, default: float) -> float:
        """The value in force (a reboot-required one set since boot still answers its boot value)."""
        i = self._index.get(name)
        if i is None:
            return default
        boot = self._boot_values.get(name)
        return self._entries[i].value if boot is None else boot

    @property
    def pending_reboot(self) -> frozenset[str]:
        """Reboot-required names whose stored value differs from the one in force."""
        return frozenset(n for n, v in self._boot_values.items() if self._entries[self._index[n]].value != v)

    def apply_at_boot(self) -> frozenset[str]:
        """A fresh boot: every stored value is in force. Returns the names that changed."""
        changed = self.pending_reboot
        self._boot_values.clear()
        self.version += 1
        return changed

    def drop(self, names: Iterable[str]) -> None:
        """Remove names (a board that does not have them: a SITL lacks the real boards' serial/PWM names)."""
        gone = set(names)
        self._entries = [e for e in self._entries if e.name not in gone]
        self._index = {e.name: i for i, e in enumerate(self._entries)}
        for n in gone:
            self._boot_values.pop(n, None)
        self.version += 1

    def reset_to_defaults(self, keep: Callable[[str], bool]) -> None:
        """PX4's ``param reset_all KEEP...`` at boot: every name not kept returns to PX4's default (from the
        metadata fixture; a name it does not know keeps its value)."""
        for i, e in enumerate(self._entries):
            meta = lookup(e.name)
            if keep(e.name) or meta is None:
                continue
            self._entries[i] = ParamEntry(e.name, float(meta.default), e.type_id)
        self.version += 1

    def entry(self, name: str) -> ParamEntry | None:
        i = self._index.get(name)
        return None if i is None else self._entries[i]

    def index_of(self, name: str) -> int:
        return self._index.get(name, -1)

    def by_index(self, index: int) -> ParamEntry | None:
        if 0 <= index < len(self._entries):
            return self._entries[index]
        return None

    def set(self, name: str, value: float) -> ParamEntry | None:
        """Set a known parameter (integers rounded); returns the new entry or None for an unknown name."""
        i = self._index.get(name)
        if i is None or not math.isfinite(value):
            return None
        old = self._entries[i]
        new = ParamEntry(name, float(round(value)) if old.is_int else float(value), old.type_id)
        if reboot_required(name) and name not in self._boot_values:
            self._boot_values[name] = old.value  # PX4 applies it at the next boot
        self._entries[i] = new
        self.version += 1
        return new

    def entries(self) -> list[ParamEntry]:
        return list(self._entries)
