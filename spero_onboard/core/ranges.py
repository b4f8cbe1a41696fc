"""Finite, physically meaningful ranges for config fields, checked with the key named and the fix.

A section declares ``RANGES = {"field": Range(lo, hi, unit, ...)}`` and its ``validate()`` appends
``check_ranges(self, "section", RANGES, problems)``. The check refuses NaN and infinities (unless the
range allows NaN, as the servos' "hold" kill value), values outside ``[lo, hi]`` (``lo_open`` /
``hi_open`` make an end exclusive), and names the field's default as the fix. A field a problem already
names (e.g. a cross-field check) is not reported twice. Tuples of numbers are checked element by element.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Range:
    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False
    allow_nan: bool = False  # NaN has a meaning for this field (e.g. a servo's kill value: hold)
    why: str = ""  # a short reason for the bounds, shown with the fix

    def contains(self, v: float) -> bool:
        if math.isnan(v):
            return self.allow_nan
        if not math.isfinite(v):
            return False
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def describe(self) -> str:
        lo = "(" if self.lo_open else "["
        hi = ")" if self.hi_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        nan = " or nan" if self.allow_nan else ""
        return f"{lo}{_num(self.lo)}, {_num(self.hi)}{hi}{unit}{nan}"


def _num(v: float) -> str:
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e15 else f"{v:g}"


def _default(obj: object, name: str) -> object:
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
    return None


def _fmt_default(d: object) -> str:
    if isinstance(d, tuple):
        return "[" + ", ".join(_fmt_default(x) for x in d) + "]"
    if isinstance(d, float):
        return "nan" if math.isnan(d) else _num(d)
    return repr(d)


def check_ranges(obj: object, prefix: str, ranges: Mapping[str, Range], problems: Sequence[str] = ()) -> list[str]:
    """Problems for every field of ``obj`` in ``ranges`` whose value (or any element) lies outside it.
    Fields already named in ``problems`` are skipped."""
    out: list[str] = []
    for name, rng in ranges.items():
        key = f"{prefix}.{name}" if prefix else name
        if any(p.startswith((f"{key}:", f"{key} ", f"{key}[")) or f" {key}:" in p for p in problems):
            continue
        value = getattr(obj, name)
        items: tuple[object, ...] = value if isinstance(value, tuple) else (value,)
        bad = [v for v in items if isinstance(v, bool) or not isinstance(v, int | float) or not rng.contains(float(v))]
        if not bad:
            continue
        shown = _fmt_default(value) if isinstance(value, tuple) else _fmt_default(float(value))
        if isinstance(value, int) and not isinstance(value, bool):
            shown = str(value)
        each = "each value " if isinstance(value, tuple) else "a value "
        why = f" ({rng.why})" if rng.why else ""
        default = _default(obj, name)
        fix = f" (default {_fmt_default(default)})" if default is not None else ""
        out.append(f"{key}: {shown} is outside {rng.describe()}{why}; set {each}in that range{fix}")
    return out
