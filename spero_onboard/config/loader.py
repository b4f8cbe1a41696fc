"""TOML into frozen dataclasses, generically, with every problem reported at once.

The rules (one place, so every section behaves the same):

- a dataclass field's name is its TOML key; a nested dataclass is a sub-table;
- a field without a default is REQUIRED; ``X | None = None`` fields may be left out (TOML has no null);
- a partial sub-table keeps the field's DEFAULT INSTANCE for the keys it leaves out (so
  ``[modes.rotor_spin_up] timeout_s = 8`` keeps that state's own default ``min_s``, not the class's);
- ``float`` accepts an integer; ``int`` refuses a float and a boolean; ``bool`` accepts only true/false;
- ``tuple[X, ...]`` and ``tuple[X, Y, Z]`` come from arrays (the fixed form checks the length);
- ``Enum`` fields come from the member's value or name (a string), ``Literal[...]`` from one of its values;
- ``dict[str, X]`` comes from a table of X;
- unknown keys are problems, with the closest valid key suggested;
- after a section parses cleanly its own ``validate() -> list[str]`` runs and its problems are added.

Nothing raises until the end: ``parse_into`` collects problems and ``parse_config`` raises one
``ConfigError`` holding all of them.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import re
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar, Union, get_args, get_origin

T = TypeVar("T")

_MISSING = object()


def _describe(tp: Any) -> str:
    """The expected form of a value, in words for the operator."""
    origin = get_origin(tp)
    if tp is bool:
        return "true or false"
    if tp is int:
        return "an integer"
    if tp is float:
        return "a number"
    if tp is str:
        return "a string"
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return "one of " + ", ".join(repr(_enum_text(m)) for m in tp)
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"an array of {_plural(args[0])}"
        return f"an array of {len(args)} " + (_plural(args[0]) if len(set(args)) == 1 else "values")
    if origin is dict:
        return f"a table of {_plural(get_args(tp)[1])}"
    if dataclasses.is_dataclass(tp):
        return "a table"
    if origin in (Union, types.UnionType):
        return " or ".join(_describe(a) for a in get_args(tp) if a is not type(None))
    return str(tp)


def _plural(tp: Any) -> str:
    return {int: "integers", float: "numbers", str: "strings", bool: "booleans"}.get(tp, _describe(tp))


def _enum_text(member: enum.Enum) -> str:
    return member.value if isinstance(member.value, str) else member.name


def _got(value: Any) -> str:
    if isinstance(value, dict):
        return "a table"
    text = repr(value)
    if len(text) > 80:
        text = text[:77] + "..."
    if isinstance(value, list):
        return f"an array {text}"
    return text


def _convert(tp: Any, value: Any, key: str, problems: list[str], base: Any = None, *, best: _Best | None = None) -> Any:
    """``value`` (from TOML) as type ``tp``, or ``_MISSING`` after appending a problem. With ``best`` (best
    effort) a sub-table with problems still gives an instance (see ``_parse_dataclass``)."""
    origin = get_origin(tp)
    expected = _describe(tp)
    bad = f"{key}: expected {expected}, got {_got(value)}"
    if origin in (Union, types.UnionType):
        options = [a for a in get_args(tp) if a is not type(None)]
        if len(options) == 1:
            return _convert(options[0], value, key, problems, base, best=best)
        for option in options:
            trial: list[str] = []
            converted = _convert(option, value, key, trial)
            if not trial:
                return converted
        problems.append(bad)
        return _MISSING
    if tp is Any:
        return value
    if tp is bool:
        if isinstance(value, bool):
            return value
        problems.append(bad)
        return _MISSING
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        problems.append(bad)
        return _MISSING
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        problems.append(bad)
        return _MISSING
    if tp is str:
        if isinstance(value, str):
            return value
        problems.append(bad)
        return _MISSING
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        if isinstance(value, str):
            for member in tp:
                if value in (member.name, member.value) or value.upper() == member.name:
                    return member
        elif isinstance(value, int) and not isinstance(value, bool):
            for member in tp:
                if member.value == value:
                    return member
        problems.append(bad)
        return _MISSING
    if origin is typing.Literal:
        if value in get_args(tp) and not isinstance(value, bool):
            return value
        problems.append(bad)
        return _MISSING
    if origin is tuple:
        if not isinstance(value, list):
            problems.append(bad)
            return _MISSING
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                problems.append(f"{key}: expected {expected}, got {len(value)} values {value!r}")
                return _MISSING
            item_types = list(args)
        out = []
        ok = True
        for i, (item_tp, item) in enumerate(zip(item_types, value, strict=True)):
            converted = _convert(item_tp, item, f"{key}[{i}]", problems)
            ok = ok and converted is not _MISSING
            out.append(converted)
        return tuple(out) if ok else _MISSING
    if origin is dict:
        if not isinstance(value, dict):
            problems.append(bad)
            return _MISSING
        _, value_tp = get_args(tp)
        result = {}
        ok = True
        for k, v in value.items():
            converted = _convert(value_tp, v, f"{key}.{k}", problems)
            ok = ok and converted is not _MISSING
            result[k] = converted
        return result if ok else _MISSING
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, dict):
            problems.append(f"{key}: expected a table [{key}], got {_got(value)}")
            return _MISSING
        return _parse_dataclass(tp, value, key, problems, base, best=best)
    problems.append(f"{key}: the loader cannot read a field of type {tp!r} (a bug in the schema)")
    return _MISSING


def _default_of(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


@dataclasses.dataclass(slots=True)
class _Best:
    """Best-effort parsing: the full keys whose value was replaced by its default (or a placeholder for a
    required key) because it was missing or wrong; their sections' checks still run on the rest."""

    substituted: list[str] = dataclasses.field(default_factory=list)


def _placeholder(tp: Any, key: str, best: _Best) -> Any:
    """A stand-in for a required value that is missing or wrong (never used for flying: the file has problems)."""
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        return None
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _parse_dataclass(tp, {}, key, [], None, best=best)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return next(iter(tp))
    if origin is typing.Literal:
        return get_args(tp)[0]
    return {bool: False, int: 0, float: 0.0, str: ""}.get(tp, () if origin is tuple else {} if origin is dict else None)


def _names_substituted(text: str, prefix: str, best: _Best) -> bool:
    """A section's problem that is about a value the loader substituted (the real problem is reported)."""
    for key in best.substituted:
        if key in text:
            return True
        section, _, name = key.rpartition(".")
        if section == prefix and re.search(rf"(?<![\w.]){re.escape(name)}(?!\w)", text):
            return True
    return False


def _parse_dataclass(
    cls: type[T],
    data: Mapping[str, Any],
    prefix: str,
    problems: list[str],
    base: Any = None,
    *,
    best: _Best | None = None,
) -> Any:
    """``base`` (the field's default instance) supplies the keys a partial sub-table leaves out. With ``best``,
    a missing or wrong value is replaced by its default (or a placeholder) so the instance is still built and
    its ``validate()`` still runs on the other fields (its problems about a replaced value are dropped)."""
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.init]  # type: ignore[arg-type]
    names = [f.name for f in fields]
    where = f"{prefix}." if prefix else ""
    before = len(problems)
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(key, names, n=1, cutoff=0.6)
            hint = f"did you mean {close[0]!r}? " if close else ""
            problems.append(f"{where}{key}: unknown key; {hint}valid keys: {', '.join(names)}")
    kwargs: dict[str, Any] = {}
    for f in fields:
        tp = hints[f.name]
        key = f"{where}{f.name}"
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if f.name not in data:
            if base is not None:
                kwargs[f.name] = getattr(base, f.name)
                continue
            if required:
                if dataclasses.is_dataclass(tp):
                    problems.append(f"{key}: required table missing; add a [{key}] table")
                else:
                    problems.append(f"{key}: required key missing; add {f.name} = <{_describe(tp)}>")
                if best is not None:
                    best.substituted.append(key)
                    kwargs[f.name] = _placeholder(tp, key, best)
            continue
        nested_base = _default_of(f) if dataclasses.is_dataclass(tp) else None
        converted = _convert(tp, data[f.name], key, problems, nested_base, best=best)
        if converted is not _MISSING:
            kwargs[f.name] = converted
        elif best is not None:
            best.substituted.append(key)
            if base is not None:
                kwargs[f.name] = getattr(base, f.name)
            elif not required:
                kwargs[f.name] = _default_of(f)
            else:
                kwargs[f.name] = _placeholder(tp, key, best)
    if len(problems) != before and best is None:
        return _MISSING
    try:
        instance = cls(**kwargs)
    except (TypeError, ValueError) as exc:
        problems.append(f"{prefix or 'config'}: {exc}")
        return _MISSING
    validate = getattr(instance, "validate", None)
    if callable(validate):
        for problem in validate():
            text = _qualify(str(problem), prefix, names)
            if best is None or not _names_substituted(text, prefix, best):
                problems.append(text)
    return instance


def _qualify(text: str, prefix: str, names: list[str]) -> str:
    """A section's own problem with its full key: "url: ..." in [fc1] becomes "fc1.url: ..."."""
    if not prefix or text.startswith((f"{prefix}.", f"{prefix}:", f"{prefix} ")):
        return text
    head = text.split(":", 1)[0].split(" ", 1)[0].split(".", 1)[0]
    if head in names:
        return f"{prefix}.{text}"
    return f"{prefix}: {text}"


def parse_into(cls: type[T], data: Mapping[str, Any], prefix: str, problems: list[str]) -> T | None:
    """Build ``cls`` from ``data``; append every problem to ``problems``; None when any was found."""
    before = len(problems)
    result = _parse_dataclass(cls, data, prefix, problems)
    if result is _MISSING or len(problems) != before:
        return None
    return typing.cast(T, result)


def parse_best_effort(cls: type[T], data: Mapping[str, Any], prefix: str, problems: list[str]) -> T | None:
    """Every problem of ``data`` at once: a section with a wrong or missing value still runs its own checks
    on its other values (and the cross-section checks still run), with the wrong value replaced by its
    default. Returns that best-effort instance (None when not even that could be built): use it only to
    run further checks, never to fly, when ``problems`` grew."""
    result = _parse_dataclass(cls, data, prefix, problems, None, best=_Best())
    return None if result is _MISSING else typing.cast(T, result)
