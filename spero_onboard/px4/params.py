"""QGroundControl parameter files: parse, write, and the two files shipped with the package.

Format (what QGC's "Save to file" writes and MAVProxy's ``param load`` reads)::

    # comment lines start with '#'
    sysid<TAB>compid<TAB>NAME<TAB>value<TAB>type

``type`` is a MAV_PARAM_TYPE number: 6 = INT32, 9 = REAL32 (PX4 uses only these two).

Project convention for comments (QGC and MAVProxy ignore them): a comment line directly above a
parameter line that reads ``# NAME: why`` documents that parameter; ``# NAME (essential): why``
also marks it ESSENTIAL, meaning a wrong value on the board refuses arming (see ``preflight``).

The canonical files live in ``spero_onboard/px4/data/fc1.params`` and ``fc2.params`` (installed as
package data); ``default_param_file(fc)`` returns their path.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

from spero_onboard.errors import ConfigError


class ParamType(IntEnum):
    """MAV_PARAM_TYPE values PX4 uses."""

    INT32 = 6
    REAL32 = 9


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter of a board's file: what it must be, and why."""

    name: str
    value: float
    type: ParamType
    essential: bool = False
    why: str = ""
    sysid: int = 1
    compid: int = 1


_DOC_RE = re.compile(r"^#\s*([A-Z][A-Z0-9_]*)\s*(\(essential\))?\s*:\s*(.*)$")
_MAX_NAME_LEN = 16  # MAVLink param_id is char[16]
# the package's data folder (a plain directory in every install: importlib.resources would cost the daemon's
# start-up its tempfile and shutil imports, ~5 ms, for the same path)
DATA_DIR = Path(__file__).resolve().parent / "data"


def default_param_file(fc: int) -> Path:
    """The shipped parameter file of FC1 (stop-rotor board) or FC2 (standard VTOL)."""
    if fc not in (1, 2):
        raise ValueError(f"fc must be 1 or 2, got {fc!r}")
    return DATA_DIR / f"fc{fc}.params"


def parse_params(text: str, source: str = "<text>") -> list[ParamSpec]:
    """Parse a QGC parameter file. Every malformed line is reported at once, with its line number."""
    problems: list[str] = []
    specs: list[ParamSpec] = []
    seen: set[str] = set()
    pending_doc: tuple[str, bool, str] | None = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            pending_doc = None
            continue
        if line.startswith("#"):
            m = _DOC_RE.match(line)
            pending_doc = (m.group(1), m.group(2) is not None, m.group(3).strip()) if m else pending_doc
            continue
        fields = line.split("\t") if "\t" in line else line.split()
        where = f"{source}:{lineno}"
        if len(fields) != 5:
            problems.append(f"{where}: expected 5 fields (sysid compid NAME value type), got {len(fields)}")
            continue
        sysid_s, compid_s, name, value_s, type_s = (f.strip() for f in fields)
        try:
            sysid, compid, type_n = int(sysid_s), int(compid_s), int(type_s)
        except ValueError:
            problems.append(f"{where}: sysid, compid, type must be integers: {sysid_s!r} {compid_s!r} {type_s!r}")
            continue
        if type_n not in (ParamType.INT32, ParamType.REAL32):
            problems.append(f"{where}: {name}: type {type_n} is not 6 (INT32) or 9 (REAL32)")
            continue
        ptype = ParamType(type_n)
        try:
            value = float(value_s)
        except ValueError:
            problems.append(f"{where}: {name}: value {value_s!r} is not a number")
            continue
        if not math.isfinite(value):
            problems.append(f"{where}: {name}: value {value_s!r} is not finite")
            continue
        if ptype is ParamType.INT32 and value != int(value):
            problems.append(f"{where}: {name}: INT32 parameter has a fractional value {value_s!r}")
            continue
        if not name or len(name) > _MAX_NAME_LEN:
            problems.append(f"{where}: parameter name {name!r} must be 1..{_MAX_NAME_LEN} characters")
            continue
        if name in seen:
            problems.append(f"{where}: {name} appears twice")
            continue
        seen.add(name)
        essential, why = False, ""
        if pending_doc is not None and pending_doc[0] == name:
            essential, why = pending_doc[1], pending_doc[2]
        pending_doc = None
        specs.append(ParamSpec(name, value, ptype, essential, why, sysid, compid))
    if problems:
        raise ConfigError(problems)
    return specs


def load_params(path: Path | str) -> list[ParamSpec]:
    """Read and parse a parameter file (errors name the file and line)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"{p}: cannot read parameter file: {exc.strerror or exc}"]) from exc
    return parse_params(text, source=str(p))


def format_value(spec: ParamSpec) -> str:
    """The value as QGC writes it: an integer for INT32, the shortest float32-exact form for REAL32."""
    if spec.type is ParamType.INT32:
        return str(int(spec.value))
    text = f"{as_float32(spec.value):.9g}"
    # Prefer the short decimal if it rounds to the same float32 (0.95 rather than 0.949999988).
    short = repr(spec.value)
    return short if as_float32(float(short)) == as_float32(spec.value) else text


def write_params(specs: Iterable[ParamSpec], header: Iterable[str] = ()) -> str:
    """Serialise to the QGC format, keeping the project's ``# NAME (essential): why`` comments."""
    out = [f"# {h}" if not h.startswith("#") else h for h in header]
    out.append("# Vehicle-Id\tComponent-Id\tName\tValue\tType")
    for s in specs:
        if s.why or s.essential:
            out.append(f"# {s.name}{' (essential)' if s.essential else ''}: {s.why}".rstrip())
        out.append(f"{s.sysid}\t{s.compid}\t{s.name}\t{format_value(s)}\t{int(s.type)}")
    return "\n".join(out) + "\n"


def as_mapping(specs: Iterable[ParamSpec]) -> dict[str, ParamSpec]:
    return {s.name: s for s in specs}


def essential_names(specs: Iterable[ParamSpec]) -> frozenset[str]:
    return frozenset(s.name for s in specs if s.essential)


def as_float32(value: float) -> float:
    """Round to the nearest float32, as a PARAM_VALUE carries it."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def encode_param_value(value: float, ptype: ParamType) -> float:
    """The ``param_value`` float of PARAM_SET / PARAM_VALUE as PX4 sends it.

    PX4 uses byte-wise encoding (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE): an INT32 parameter's
    four bytes are carried unchanged in the float field, so the float's numeric value is meaningless.
    """
    if ptype is ParamType.INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return as_float32(value)


def decode_param_value(raw: float, ptype: ParamType | int) -> float:
    """Inverse of ``encode_param_value``: the parameter's real value from PARAM_VALUE's float."""
    if int(ptype) == ParamType.INT32:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return raw


def values_equal(expected: ParamSpec, actual: float) -> bool:
    """Whether a board's (decoded) value equals the file's, at the precision PARAM_VALUE carries."""
    if expected.type is ParamType.INT32:
        return math.isfinite(actual) and int(expected.value) == actual
    if not math.isfinite(actual):
        return False
    e, a = as_float32(expected.value), as_float32(actual)
    return e == a or math.isclose(e, a, rel_tol=1e-6, abs_tol=1e-7)


def to_values(specs: Iterable[ParamSpec]) -> dict[str, float]:
    """Name -> value, e.g. to seed an emulated board."""
    return {s.name: s.value for s in specs}


def merge_overrides(specs: Iterable[ParamSpec], overrides: Mapping[str, float]) -> list[ParamSpec]:
    """A copy with some values replaced (tests: a board set up wrong)."""
    out: list[ParamSpec] = []
    for s in specs:
        if s.name in overrides:
            out.append(ParamSpec(s.name, float(overrides[s.name]), s.type, s.essential, s.why, s.sysid, s.compid))
        else:
            out.append(s)
    return out
