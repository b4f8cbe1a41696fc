"""PX4's own parameter metadata for every name of the shipped files (pure; a trimmed copy of PX4's).

``data/px4_metadata.json`` holds, per parameter name of ``fc1.params`` / ``fc2.params`` (and the few more
names the tools reason about), what PX4's build declares: type, default, min, max, enum values, bitmask
bits, reboot-required, and whether the name exists only on real boards (absent from SITL). Its source,
PX4 version and licence are in the file's header and in ``data/LICENSE-PX4``; it is regenerated from PX4's
generated metadata with ``python -m spero_onboard.px4.metadata REFERENCE_DIR`` (the folder holding PX4's
``sitl_parameters.json``), so a newer PX4 is one command away.

``check_value(name, value, type)`` names every way a value breaks PX4's declaration: the test over both
files (tests/unit/test_px4_metadata.py) runs it on every line.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from spero_onboard.px4.params import DATA_DIR, ParamType

METADATA_FILE = "px4_metadata.json"

# Names that exist only on real boards (PX4 SITL builds neither the serial-port generator's parameters nor
# the PWM driver): where their definitions come from in PX4's source (the same commit as the SITL metadata).
_PWM_SOURCE = (
    "src/drivers/px4io/module.yaml (MAIN outputs on a board with an IO processor, the Pixhawk 6X) and "
    "src/drivers/pwm_out/module.yaml: standard_params"
)
_SERIAL_SOURCE = "Tools/serial/serial_params.c.jinja + Tools/serial/generate_config.py (serial_ports)"
_BAUD_VALUES = (
    0, 50, 75, 110, 134, 150, 200, 300, 600, 1200, 1800, 2400, 4800, 9600, 19200, 38400, 57600, 115200,
    230400, 460800, 500000, 921600, 1000000, 1500000, 2000000, 3000000,
)  # fmt: skip
# generate_config.py's port indices (a board offers its own subset; the Pixhawk 6X has TELEM 2 = 102)
_PORT_VALUES = (0, 6, 101, 102, 103, 104, 201, 202, 203, 300, 301, 401, 1000)


def _board_only_definitions() -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for n in range(1, 9):
        # px4io: disarmed {800..2200, default 900}, min {800..1400, 1000}, max {1600..2200, 2000}; pwm_out the
        # same ranges (disarmed default 1000). None is rebootRequired.
        out[f"PWM_MAIN_DIS{n}"] = {"type": "Int32", "default": 900, "min": 800, "max": 2200, "source": _PWM_SOURCE}
        out[f"PWM_MAIN_MIN{n}"] = {"type": "Int32", "default": 1000, "min": 800, "max": 1400, "source": _PWM_SOURCE}
        out[f"PWM_MAIN_MAX{n}"] = {"type": "Int32", "default": 2000, "min": 1600, "max": 2200, "source": _PWM_SOURCE}
    out["SER_TEL2_BAUD"] = {
        "type": "Int32", "default": 921600, "values": list(_BAUD_VALUES), "rebootRequired": True,
        "source": _SERIAL_SOURCE,
    }  # fmt: skip
    for i in range(3):
        out[f"MAV_{i}_CONFIG"] = {
            "type": "Int32", "default": 101 if i == 0 else 0, "values": list(_PORT_VALUES), "rebootRequired": True,
            "source": _SERIAL_SOURCE,
        }  # fmt: skip
    return out


@dataclass(frozen=True, slots=True)
class ParamMeta:
    """What PX4 declares for one parameter."""

    name: str
    type: ParamType
    default: float
    min: float | None = None
    max: float | None = None
    values: frozenset[float] | None = None  # an enum: only these
    bitmask_bits: frozenset[int] | None = None  # a bitmask: only these bits
    reboot_required: bool = False
    board_only: bool = False  # exists only on real boards (absent from SITL)


def _meta_from(name: str, d: Mapping[str, Any]) -> ParamMeta:
    t = ParamType.INT32 if d["type"] == "Int32" else ParamType.REAL32
    values = d.get("values")
    bits = d.get("bitmask")
    return ParamMeta(
        name=name,
        type=t,
        default=float(d["default"]),
        min=None if d.get("min") is None else float(d["min"]),
        max=None if d.get("max") is None else float(d["max"]),
        values=None if values is None else frozenset(float(v) for v in values),
        bitmask_bits=None if bits is None else frozenset(int(b) for b in bits),
        reboot_required=bool(d.get("rebootRequired", False)),
        board_only=bool(d.get("board_only", False)),
    )


@cache
def _load() -> tuple[dict[str, Any], dict[str, ParamMeta]]:
    path = DATA_DIR / METADATA_FILE
    doc = json.loads(path.read_text(encoding="utf-8"))
    table = {name: _meta_from(name, d) for name, d in doc["parameters"].items()}
    return doc, table


def metadata() -> dict[str, ParamMeta]:
    """Name -> ``ParamMeta`` for every name the fixture holds."""
    return dict(_load()[1])


def provenance() -> dict[str, str]:
    """The fixture's source, PX4 version and licence."""
    doc = _load()[0]
    return {k: str(doc[k]) for k in ("source", "px4_version", "licence")}


def lookup(name: str) -> ParamMeta | None:
    return _load()[1].get(name)


def reboot_required(name: str) -> bool:
    m = lookup(name)
    return m is not None and m.reboot_required


def board_only(name: str) -> bool:
    """A name PX4 has only on real boards (serial-port configuration, the PWM driver's ranges)."""
    m = lookup(name)
    return m is not None and m.board_only


def _fmt(v: float) -> str:
    return str(int(v)) if math.isfinite(v) and v == int(v) else f"{v:g}"


def check_value(name: str, value: float, ptype: ParamType | int) -> list[str]:
    """Every way ``value`` (of MAV_PARAM_TYPE ``ptype``) breaks PX4's declaration of ``name``; [] = fine."""
    m = lookup(name)
    if m is None:
        return [f"{name}: not a PX4 parameter (neither in PX4's SITL metadata nor a known board-only name)"]
    problems: list[str] = []
    if int(ptype) != int(m.type):
        problems.append(f"{name}: type {int(ptype)} but PX4 declares {m.type.name} ({int(m.type)})")
    if not math.isfinite(value):
        return [*problems, f"{name}: value {value} is not finite"]
    if m.type is ParamType.INT32 and value != int(value):
        problems.append(f"{name}: {value:g} is not an integer (PX4 declares INT32)")
    if m.min is not None and value < m.min:
        problems.append(f"{name}: {_fmt(value)} is below PX4's minimum {_fmt(m.min)}")
    if m.max is not None and value > m.max:
        problems.append(f"{name}: {_fmt(value)} is above PX4's maximum {_fmt(m.max)}")
    if m.values is not None and value not in m.values:
        allowed = ", ".join(_fmt(v) for v in sorted(m.values))
        problems.append(f"{name}: {_fmt(value)} is not one of PX4's values ({allowed})")
    if m.bitmask_bits is not None and value == int(value):
        extra = int(value) & ~sum(1 << b for b in m.bitmask_bits)
        if int(value) < 0 or extra:
            problems.append(f"{name}: {_fmt(value)} sets bits PX4 does not define (defined: {sorted(m.bitmask_bits)})")
    return problems


# ---- regeneration from PX4's generated metadata ------------------------------------------------------


def trim(reference_dir: Path, names: Iterable[str], *, px4_version: str, extra: Iterable[str] = ()) -> dict[str, Any]:
    """The fixture's content: PX4's SITL metadata for ``names`` (+ ``extra``), the board-only definitions
    for the names SITL lacks. Raises ValueError naming a name that is in neither."""
    doc = json.loads((reference_dir / "sitl_parameters.json").read_text(encoding="utf-8"))
    sitl = {p["name"]: p for p in doc["parameters"]}
    board = _board_only_definitions()
    keep = ("type", "default", "min", "max", "rebootRequired")
    out: dict[str, Any] = {}
    missing: list[str] = []
    for name in sorted({*names, *extra}):
        if name in sitl:
            p = sitl[name]
            entry: dict[str, Any] = {k: p[k] for k in keep if k in p}
            if "values" in p:
                entry["values"] = [v["value"] for v in p["values"]]
            if "bitmask" in p:
                entry["bitmask"] = [b["index"] for b in p["bitmask"]]
            out[name] = entry
        elif name in board:
            out[name] = {**board[name], "board_only": True}
        else:
            missing.append(name)
    if missing:
        raise ValueError(f"not in PX4's metadata nor a known board-only name: {', '.join(missing)}")
    return {
        "source": (
            "PX4-Autopilot: the parameter metadata its build generates for px4_sitl (parameters.json), "
            f"trimmed to the names used here; board-only names from {_PWM_SOURCE}; {_SERIAL_SOURCE}"
        ),
        "px4_version": px4_version,
        "licence": "BSD-3-Clause (PX4 Development Team), see LICENSE-PX4 beside this file",
        "parameters": out,
    }


# names the tools reason about besides the files' own
EXTRA_NAMES = ("SYS_AUTOCONFIG", "MAV_TYPE", "EKF2_NOAID_TOUT", "EKF2_EV_QMIN")


def main(argv: list[str] | None = None) -> int:
    from spero_onboard.px4.params import default_param_file, load_params

    ap = argparse.ArgumentParser(description="regenerate data/px4_metadata.json from PX4's generated metadata")
    ap.add_argument("reference_dir", type=Path, help="folder with PX4's sitl_parameters.json")
    ap.add_argument("--px4-version", default="main 02e73e3 (2026-03-02)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "data" / METADATA_FILE)
    args = ap.parse_args(argv)
    names = [s.name for fc in (1, 2) for s in load_params(default_param_file(fc))]
    doc = trim(args.reference_dir, names, px4_version=args.px4_version, extra=EXTRA_NAMES)
    args.out.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"{args.out}: {len(doc['parameters'])} parameters")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
