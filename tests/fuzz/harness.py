"""A small seeded mutation fuzzer for the parsers of untrusted bytes (docs/security.md).

Each parser is a ``FuzzTarget``: valid seed inputs, the parse function, the one documented error type it
may raise, and a check that names any physically impossible value the parse let through. ``run_target``
mutates the seeds (bit flips, byte overwrites with boundary values, IEEE specials and huge numbers written
over any 4- or 8-byte field, inserted/deleted/duplicated runs, truncation, splices of two seeds) and feeds
every input to the parser. A crash is any other exception; an invalid value is a non-None answer of the
check. Everything is deterministic for a seed, so a finding is reproduced by its index.

The suite runs a few thousand inputs per target (tests/fuzz/test_fuzz.py); ``bench/fuzz.py`` runs 100,000 or
more and prints the table. Targets live in ``tests/fuzz/targets_*.py``, each module a ``TARGETS`` list.
"""

from __future__ import annotations

import importlib
import pkgutil
import random
import struct
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

_F64_SPECIALS = (float("nan"), float("inf"), -float("inf"), 1e42, -1e42, 1e308, 3.5e38, -3.5e38, 0.0, -0.0, 5e-324)
_F32_SPECIALS = (float("nan"), float("inf"), -float("inf"), 3.4e38, -3.4e38, 1e-45, 0.0)
_INT_SPECIALS = (0, 1, 0x7F, 0x80, 0xFF, 0x7FFF, 0x8000, 0xFFFF, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF)


@dataclass(frozen=True)
class FuzzTarget:
    """One parser under test.

    ``parse(data)`` is the function as the daemon calls it on bytes from the network or a file; it may raise
    only ``allowed`` (its module's documented error). ``check(data, result)`` returns a description of an
    invalid value the parser forwarded (e.g. a non-finite or out-of-room position), or None. ``max_len``
    bounds the inputs the mutator makes (the edges refuse larger ones unread)."""

    name: str
    seeds: Callable[[], Sequence[bytes]]
    parse: Callable[[bytes], object]
    allowed: tuple[type[BaseException], ...]
    check: Callable[[bytes, object], str | None] = lambda _data, _result: None
    max_len: int = 1 << 16


@dataclass
class Finding:
    index: int
    data: bytes
    what: str


@dataclass
class FuzzResult:
    target: str
    inputs: int = 0
    rejected: int = 0  # the documented error, as it should be
    crashes: list[Finding] = field(default_factory=list)
    invalid: list[Finding] = field(default_factory=list)
    slowest_s: float = 0.0
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.crashes and not self.invalid

    def summary(self) -> str:
        first = (self.crashes or self.invalid or [None])[0]
        tail = "" if first is None else f"; first #{first.index}: {first.what}"
        return (
            f"{self.target}: {self.inputs} inputs, {self.rejected} rejected, {len(self.crashes)} crashes, "
            f"{len(self.invalid)} invalid values forwarded, slowest {self.slowest_s * 1e3:.2f} ms{tail}"
        )


def mutate(seed: bytes, rng: random.Random, others: Sequence[bytes], max_len: int) -> bytes:
    """One mutation (or a few stacked) of ``seed``."""
    data = bytearray(seed)
    for _ in range(rng.choice((1, 1, 1, 2, 3, 5))):
        op = rng.randrange(10)
        n = len(data)
        if op == 0 and n:  # flip a bit
            i = rng.randrange(n)
            data[i] ^= 1 << rng.randrange(8)
        elif op == 1 and n:  # a boundary byte
            data[rng.randrange(n)] = rng.choice((0x00, 0x01, 0x7F, 0x80, 0xFE, 0xFF, rng.randrange(256)))
        elif op == 2 and n >= 8:  # an IEEE double special over any 8 bytes
            i = rng.randrange(n - 7)
            data[i : i + 8] = struct.pack("<d", rng.choice(_F64_SPECIALS))
        elif op == 3 and n >= 4:  # a float32 special or a boundary integer over any 4 bytes
            i = rng.randrange(n - 3)
            if rng.random() < 0.5:
                data[i : i + 4] = struct.pack("<f", rng.choice(_F32_SPECIALS))
            else:
                data[i : i + 4] = struct.pack("<I", rng.choice(_INT_SPECIALS))
        elif op == 4 and n >= 2:  # a boundary u16 (length fields)
            i = rng.randrange(n - 1)
            data[i : i + 2] = struct.pack("<H", rng.choice((0, 1, 0xFF, 0x100, 0x7FFF, 0xFFFF, rng.randrange(1 << 16))))
        elif op == 5 and n:  # truncate
            del data[rng.randrange(n) :]
        elif op == 6:  # insert random bytes
            i = rng.randrange(n + 1)
            data[i:i] = rng.randbytes(rng.choice((1, 2, 4, 8, 16, 64)))
        elif op == 7 and n:  # delete a run
            i = rng.randrange(n)
            del data[i : i + rng.choice((1, 2, 4, 8, 32))]
        elif op == 8 and n:  # duplicate a run
            i = rng.randrange(n)
            j = min(n, i + rng.choice((1, 4, 16, 75, 256)))
            data[j:j] = data[i:j] * rng.choice((1, 2, 8))
        elif others:  # splice with another seed
            other = rng.choice(others)
            cut_a = rng.randrange(len(data) + 1)
            cut_b = rng.randrange(len(other) + 1)
            data = data[:cut_a] + bytearray(other[cut_b:])
    if len(data) > max_len:
        del data[max_len:]
    return bytes(data)


def run_target(target: FuzzTarget, n: int, seed: int = 1, time_budget_s: float | None = None) -> FuzzResult:
    """Feed ``n`` seeded mutations of the target's seeds (the seeds themselves first) to its parser."""
    rng = random.Random(f"{target.name}:{seed}")
    seeds = list(target.seeds())
    if not seeds:
        raise ValueError(f"fuzz target {target.name} has no seed inputs")
    result = FuzzResult(target.name)
    t0 = time.perf_counter()
    for index in range(n):
        data = seeds[index] if index < len(seeds) else mutate(rng.choice(seeds), rng, seeds, target.max_len)
        start = time.perf_counter()
        try:
            out = target.parse(data)
        except target.allowed:
            result.rejected += 1
        except Exception as exc:  # any other exception is exactly the finding
            last = traceback.extract_tb(exc.__traceback__)[-1]
            result.crashes.append(
                Finding(index, data, f"{type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})")
            )
        else:
            bad = target.check(data, out)
            if bad is not None:
                result.invalid.append(Finding(index, data, bad))
        elapsed = time.perf_counter() - start
        result.slowest_s = max(result.slowest_s, elapsed)
        result.inputs += 1
        if time_budget_s is not None and time.perf_counter() - t0 > time_budget_s:
            break
    result.wall_s = time.perf_counter() - t0
    return result


def all_targets() -> list[FuzzTarget]:
    """Every ``TARGETS`` of the ``tests/fuzz/targets_*.py`` modules, in module-name order."""
    import tests.fuzz as pkg

    out: list[FuzzTarget] = []
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("targets_"):
            module = importlib.import_module(f"tests.fuzz.{info.name}")
            out.extend(module.TARGETS)
    return out
