"""``fast_init``: a frozen, slotted dataclass built at close to the cost of a mutable one.

A frozen dataclass's generated ``__init__`` writes each field with ``object.__setattr__(self, name, value)``
(the class's own ``__setattr__`` refuses every write): a call through a wrapper descriptor and a name lookup per
field, ~140 ns a field on CPython 3.11 against ~10 ns for a plain slot store. The daemon builds ~30 such messages
(~200 fields) every tick, ~8 % of its tick (py-spy on ``spero-onboard sim``; docs/performance.md).

``@fast_init`` (above ``@dataclass(frozen=True, slots=True)``) replaces the generated ``__init__`` by one with the
same signature, defaults, default factories and ``__post_init__`` call, which writes the slots without that call:

- five fields or more, and a class whose only base is ``object``: the instance is switched to a mutable twin of
  the class (the same ``__slots__``, so the same memory layout: CPython allows ``__class__`` assignment between
  such types), its fields are stored as plain slot stores, and it is switched back before ``__post_init__``
  (the default factories run before the switch, so nothing raises in between; an instance of a subclass, another
  layout, takes the standard ``__init__``, as does a class with a ``__weakref__`` slot);
- otherwise each slot is written through its own member descriptor (``Cls.name.__set__``, what
  ``object.__setattr__`` ends up calling), without the name lookup.

Everything else is the dataclass's own: equality, hash, repr, ``replace``, pickling and the frozen ``__setattr__``
(an object is frozen from the moment ``__init__`` returns, and ``__post_init__`` runs on the frozen class as
before). Classes with ``InitVar`` or ``init=False`` fields are refused (the generated code does not handle them), as
are field names starting with ``__fast_init_`` (the generated code's own).
tests/unit/test_frozen.py checks every decorated class of the package against the standard ``__init__`` it
replaces (kept as ``STANDARD_INITS[cls]``): the same signature, the same field values to the object, fresh
default factories, frozen after construction.
"""

from __future__ import annotations

import dataclasses
import inspect
import types
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")

SWAP_MIN_FIELDS = 5  # below this the descriptor writes are cheaper than the two class switches (measured on 3.11)

_PREFIX = "__fast_init_"  # the generated code's own names (a field may not start with it)
STANDARD_INITS: dict[type, Callable[..., None]] = {}  # decorated class -> the dataclass's own __init__ (tests)


def fast_init(cls: type[T]) -> type[T]:
    """Replace a frozen, slotted dataclass's ``__init__`` by an equivalent without per-field ``object.__setattr__``."""
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in cls.__dict__:
        raise TypeError(f"fast_init: {cls.__qualname__} is not a @dataclass(frozen=True, slots=True)")
    fields = dataclasses.fields(cls)  # type: ignore[arg-type]  # checked to be a dataclass above
    std_init: Callable[..., None] = cls.__dict__["__init__"]
    sig = inspect.signature(std_init)
    names = [p for p in sig.parameters if p != "self"]
    if any(not f.init for f in fields) or names != [f.name for f in fields]:
        raise TypeError(f"fast_init: {cls.__qualname__} has init=False or InitVar fields (not supported)")

    if any(f.name.startswith(_PREFIX) for f in fields):
        raise TypeError(f"fast_init: {cls.__qualname__} has a field named {_PREFIX}* (the generated code's own names)")
    slots = cls.__dict__["__slots__"]
    env: dict[str, Any] = {f"{_PREFIX}Cls": cls, f"{_PREFIX}os": object.__setattr__, f"{_PREFIX}std": std_init}
    swap = len(fields) >= SWAP_MIN_FIELDS and cls.__bases__ == (object,) and "__weakref__" not in slots
    args: list[str] = []
    kw_only = False
    body: list[str] = []
    if swap:  # a subclass (another layout, another class to end as) takes the standard path
        given = ", ".join(f"{f.name}={f.name}" for f in fields)
        body.append(f"    if self.__class__ is not {_PREFIX}Cls:\n        return {_PREFIX}std(self, {given})")
        env[f"{_PREFIX}Mut"] = type(cls.__name__, (), {"__slots__": slots, "__module__": cls.__module__})
    for f in fields:  # the default factories first: nothing can raise between the two class switches
        p = sig.parameters[f.name]
        if p.kind is inspect.Parameter.KEYWORD_ONLY and not kw_only:
            args.append("*")
            kw_only = True
        args.append(f.name)
        if f.default_factory is not dataclasses.MISSING:
            env[f"{_PREFIX}factory_{f.name}"] = f.default_factory
            env[f"{_PREFIX}has_{f.name}"] = p.default  # the dataclass's own sentinel for "not given"
            body.append(f"    if {f.name} is {_PREFIX}has_{f.name}:\n        {f.name} = {_PREFIX}factory_{f.name}()")
    if swap:
        body.append(f"    {_PREFIX}os(self, '__class__', {_PREFIX}Mut)")
        body.extend(f"    self.{f.name} = {f.name}" for f in fields)
        body.append(f"    self.__class__ = {_PREFIX}Cls")
    else:
        for f in fields:
            slot = inspect.getattr_static(cls, f.name, None)
            if not isinstance(slot, types.MemberDescriptorType):
                raise TypeError(f"fast_init: {cls.__qualname__}.{f.name} is not a slot (a base without slots?)")
            env[f"{_PREFIX}set_{f.name}"] = slot.__set__
            body.append(f"    {_PREFIX}set_{f.name}(self, {f.name})")
    if hasattr(cls, "__post_init__"):
        body.append("    self.__post_init__()")
    if not body:
        body.append("    pass")
    src = f"def __init__(self, {', '.join(args)}) -> None:\n" + "\n".join(body) + "\n"
    exec(src, env)  # generated from the class's own field names, as dataclasses itself does
    init = env["__init__"]
    init.__defaults__ = std_init.__defaults__
    init.__kwdefaults__ = std_init.__kwdefaults__
    init.__annotations__ = dict(std_init.__annotations__)
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__module__ = cls.__module__
    init.__doc__ = std_init.__doc__
    STANDARD_INITS[cls] = std_init
    type.__setattr__(cls, "__init__", init)
    return cls
