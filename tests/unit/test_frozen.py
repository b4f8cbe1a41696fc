"""``core/frozen.py`` ``fast_init`` against the dataclass ``__init__`` it replaces, for every decorated class.

Each class is built twice from the same arguments, through its ``__init__`` and through the standard one it
replaced (``STANDARD_INITS``), with a distinct object per argument: every field must hold the very object given
(a field written from the wrong argument, or not at all, fails), defaults and default factories must be the
standard's (factories fresh per object), the signature must be the same, and the object frozen and of the class
itself once built.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
from typing import Any

import pytest

import spero_onboard
from spero_onboard.core import frozen
from spero_onboard.core.frozen import STANDARD_INITS, fast_init

SIM_MODULES = ("sim.interfaces", "sim.px4.fc1", "sim.px4.fc2")  # the runner's per-tick messages


def _import_all() -> None:
    for mod in pkgutil.walk_packages(spero_onboard.__path__, "spero_onboard."):
        if not mod.name.endswith("__main__"):  # the command line itself
            importlib.import_module(mod.name)
    for name in SIM_MODULES:
        importlib.import_module(name)


_import_all()
DECORATED = sorted(STANDARD_INITS, key=lambda c: f"{c.__module__}.{c.__qualname__}")


class _Token:
    """A distinct argument, compared by identity."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"<{self.name}>"


def _standard(cls: type, **kwargs: Any) -> Any:
    obj: Any = object.__new__(cls)
    STANDARD_INITS[cls](obj, **kwargs)
    return obj


def _fields(obj: Any) -> dict[str, Any]:
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def test_the_per_tick_messages_are_decorated() -> None:
    names = {c.__qualname__ for c in DECORATED}
    assert {"ModeInputs", "ModeOutput", "MocapSample", "BodyPose", "ModeMemory", "Transition"} <= names
    assert {"PlantInputs", "PlantTruth", "Fc1Outputs", "Fc2Outputs", "Fc2Setpoint"} <= names


@pytest.mark.parametrize("cls", DECORATED, ids=lambda c: c.__qualname__)
def test_same_signature(cls: type) -> None:
    got = inspect.signature(cls.__init__)  # type: ignore[misc]
    want = inspect.signature(STANDARD_INITS[cls])
    assert str(got) == str(want)
    for a, b in zip(got.parameters.values(), want.parameters.values(), strict=True):
        assert (a.name, a.kind, a.annotation) == (b.name, b.kind, b.annotation)
        assert a.default is b.default, a.name  # the very default objects (NaN is not equal to itself)
    assert cls.__init__.__qualname__ == STANDARD_INITS[cls].__qualname__  # type: ignore[misc]


@pytest.mark.parametrize("cls", DECORATED, ids=lambda c: c.__qualname__)
def test_every_field_holds_its_argument(cls: type) -> None:
    params = [p for p in inspect.signature(STANDARD_INITS[cls]).parameters.values() if p.name != "self"]
    kwargs = {p.name: _Token(p.name) for p in params}
    try:
        want = _standard(cls, **kwargs)
    except Exception as exc:  # a __post_init__ that validates: the same refusal
        with pytest.raises(type(exc)):
            cls(**kwargs)
        return
    got = cls(**kwargs)
    assert type(got) is cls
    for name, value in _fields(got).items():
        assert value is kwargs[name], name
    assert _fields(got) == _fields(want)
    positional = [kwargs[p.name] for p in params if p.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD]
    keyword = {p.name: kwargs[p.name] for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY}
    again = cls(*positional, **keyword)
    assert all(v is kwargs[k] for k, v in _fields(again).items())
    for name in kwargs:
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(got, name, 0)


@pytest.mark.parametrize("cls", DECORATED, ids=lambda c: c.__qualname__)
def test_defaults_and_factories(cls: type) -> None:
    params = [p for p in inspect.signature(STANDARD_INITS[cls]).parameters.values() if p.name != "self"]
    required = {p.name: _Token(p.name) for p in params if p.default is inspect.Parameter.empty}
    try:
        want = _standard(cls, **required)
    except Exception as exc:
        with pytest.raises(type(exc)):
            cls(**required)
        return
    got, other = cls(**required), cls(**required)
    assert _fields(got) == _fields(want)
    for f in dataclasses.fields(cls):
        if f.default_factory is not dataclasses.MISSING:
            assert getattr(got, f.name) is not getattr(other, f.name), f"{f.name}: the factory ran once for two"
        elif f.default is not dataclasses.MISSING:
            assert getattr(got, f.name) is f.default


@pytest.mark.parametrize("n_fields", [1, frozen.SWAP_MIN_FIELDS - 1, frozen.SWAP_MIN_FIELDS, 12])
def test_both_writers_and_post_init(n_fields: int) -> None:
    seen: list[Any] = []
    ns: dict[str, Any] = {"field": dataclasses.field, "seen": seen}
    body = "".join(f"    f{i}: object\n" for i in range(n_fields - 1))
    exec(  # a class of n fields
        "from dataclasses import dataclass\n"
        "@dataclass(frozen=True, slots=True)\n"
        f"class C:\n{body}    last: list = field(default_factory=list)\n"
        "    def __post_init__(self):\n"
        "        seen.append(type(self))\n"
        "        object.__setattr__(self, 'last', self.last + [1])\n",
        ns,
    )
    cls = fast_init(ns["C"])
    args = [_Token(f"f{i}") for i in range(n_fields - 1)]
    obj = cls(*args)
    assert [getattr(obj, f"f{i}") for i in range(n_fields - 1)] == args
    assert obj.last == [1]
    assert seen == [cls]  # __post_init__ ran once, on the class itself
    with pytest.raises(dataclasses.FrozenInstanceError):
        obj.last = []
    if n_fields > 1:
        with pytest.raises(TypeError, match="missing 1 required positional argument"):
            cls(*args[1:])  # the standard message
    assert obj == _standard(cls, **{f"f{i}": a for i, a in enumerate(args)})


def test_kw_only_and_inherited_fields() -> None:
    @dataclasses.dataclass(frozen=True, slots=True)
    class Base:
        a: int

    @fast_init
    @dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
    class Child(Base):
        b: int
        c: int = 3
        d: int = 4
        e: int = 5

    obj = Child(a=1, b=2)
    assert (obj.a, obj.b, obj.c, obj.d, obj.e) == (1, 2, 3, 4, 5)
    with pytest.raises(TypeError):
        Child(1, 2)  # type: ignore[call-arg]  # keyword-only, as the standard __init__


def test_a_subclass_stays_itself() -> None:
    @fast_init
    @dataclasses.dataclass(frozen=True, slots=True)
    class Base:
        a: int
        b: int
        c: int
        d: int
        e: int

    class Plain(Base):  # a __dict__ of its own: another layout than the mutable twin's
        pass

    @dataclasses.dataclass(frozen=True, slots=True)
    class Child(Base):
        f: int = 6

    for cls, args in ((Plain, (1, 2, 3, 4, 5)), (Child, (1, 2, 3, 4, 5, 6))):
        obj = cls(*args)
        assert type(obj) is cls
        assert tuple(getattr(obj, f.name) for f in dataclasses.fields(obj)) == args
        with pytest.raises(dataclasses.FrozenInstanceError):
            obj.a = 0  # type: ignore[misc]
    plain = Plain(1, 2, 3, 4, 5)
    plain.__dict__["x"] = 1  # a plain subclass keeps its own __dict__


def test_keyword_only_subclass_names_and_weakref() -> None:
    @fast_init
    @dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
    class Kw:
        a: int
        b: int
        c: int
        d: int
        _os: int = 5  # a name the generated code could have used

    class Sub(Kw):
        pass

    assert (Sub(a=1, b=2, c=3, d=4)._os, type(Sub(a=1, b=2, c=3, d=4))) == (5, Sub)
    assert Kw(a=1, b=2, c=3, d=4, _os=9)._os == 9

    @fast_init
    @dataclasses.dataclass(frozen=True, slots=True, weakref_slot=True)
    class Weak:
        a: int
        b: int
        c: int
        d: int
        e: int

    import weakref

    w = Weak(1, 2, 3, 4, 5)
    assert weakref.ref(w)() is w
    assert (w.a, w.e) == (1, 5)


def test_a_raising_factory_raises() -> None:
    def boom() -> list[int]:
        raise ValueError("factory")

    @fast_init
    @dataclasses.dataclass(frozen=True, slots=True)
    class F:
        a: int
        b: int
        c: int
        d: int
        e: list[int] = dataclasses.field(default_factory=boom)

    with pytest.raises(ValueError, match="factory"):
        F(1, 2, 3, 4)
    assert F(1, 2, 3, 4, [7]).e == [7]


def test_refuses_what_it_cannot_build() -> None:
    @dataclasses.dataclass(slots=True)
    class Mutable:
        a: int

    @dataclasses.dataclass(frozen=True)
    class NoSlots:
        a: int

    @dataclasses.dataclass(frozen=True, slots=True)
    class NotInit:
        a: int
        b: int = dataclasses.field(default=0, init=False)

    @dataclasses.dataclass(frozen=True, slots=True)
    class WithInitVar:
        a: int
        b: dataclasses.InitVar[int]

    # a field named with the generated code's prefix (make_dataclass: a class body would mangle the name)
    OwnName = dataclasses.make_dataclass("OwnName", [("__fast_init_x", int)], frozen=True, slots=True)

    for cls in (Mutable, NoSlots, NotInit, WithInitVar, OwnName):
        with pytest.raises(TypeError, match="fast_init"):
            fast_init(cls)
