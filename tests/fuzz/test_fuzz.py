"""Every fuzz target (tests/fuzz/targets_*.py), a few thousand seeded inputs each: no exception but the
parser's documented error, no impossible value forwarded. ``bench/fuzz.py`` runs 100,000+ per target."""

from __future__ import annotations

import struct

import pytest

from tests.fuzz.harness import FuzzTarget, all_targets, mutate, run_target

pytestmark = pytest.mark.unit

SUITE_INPUTS = 3000


@pytest.mark.parametrize("target", all_targets(), ids=lambda t: t.name)
def test_target_survives_mutations(target: FuzzTarget) -> None:
    result = run_target(target, SUITE_INPUTS, seed=1)
    assert result.ok, result.summary() + "".join(f"\n  #{f.index} {f.data[:80]!r}: {f.what}" for f in
                                                 (result.crashes + result.invalid)[:5])  # fmt: skip


class _PositionError(ValueError):
    pass


def _broken_parse(data: bytes) -> object:
    """A parser with both kinds of defect: an undocumented exception and an impossible value let through."""
    if len(data) < 8:
        raise _PositionError("short")
    (x,) = struct.unpack_from("<d", data, 0)
    if data[0] == 0xFF:
        raise KeyError("undocumented")
    return x


def _finite(_data: bytes, result: object) -> str | None:
    assert isinstance(result, float)
    return None if abs(result) < 1e6 else f"position {result!r} forwarded"


def test_harness_catches_a_broken_parser() -> None:
    target = FuzzTarget("broken", lambda: [struct.pack("<dd", 1.0, 2.0)], _broken_parse, (_PositionError,), _finite)
    result = run_target(target, 3000, seed=1)
    assert result.crashes, "an undocumented exception must be a crash"
    assert result.invalid, "an impossible value forwarded must be reported"
    assert result.rejected > 0
    assert not result.ok


def test_mutations_are_deterministic_and_bounded() -> None:
    import random

    seeds = [bytes(range(100))]
    rng_a, rng_b = random.Random(7), random.Random(7)
    a = [mutate(seeds[0], rng_a, seeds, 64) for _ in range(50)]
    b = [mutate(seeds[0], rng_b, seeds, 64) for _ in range(50)]
    assert a == b
    assert all(len(m) <= 64 for m in a)
    assert len(set(a)) > 10
