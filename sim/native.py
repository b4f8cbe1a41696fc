"""The sim's arithmetic-heavy modules compiled with mypyc (part of mypy), used when their build is current.

``scripts/build_sim_native.py`` compiles ``MODULES`` into ``build/sim-native/`` (beside the sources, not in them)
and writes a manifest of the sources' hashes; ``activate`` (run by ``sim/__init__.py`` and
``sim/px4/__init__.py``) puts the compiled modules ahead of the sources only when every one of those sources is
the one compiled, for this interpreter. Anything else (no build, a source edited since, another Python, or
``SPERO_SIM_NATIVE=0``) imports the plain Python sources: the same code, the same flights
(tests/sim/test_sim_native.py flies both and compares them to the bit), only slower. ``status()`` says which.

The compiled code keeps every float operation of the source in its order (C doubles, ``-ffp-contract=off``: no
fused multiply-add) and calls the same libm; mypyc's native classes refuse attributes assigned from outside
their class body (a test that replaces a method on an instance needs ``SPERO_SIM_NATIVE=0``).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
from pathlib import Path

MODULES = ("sim.plant", "sim.px4.ekf", "sim.px4.imu", "sim.px4.mc_control", "sim.vicon")
ROOT = Path(__file__).resolve().parents[1]
BUILD_DIR = ROOT / "build" / "sim-native"
LIB_DIR = BUILD_DIR / "lib"
MANIFEST = BUILD_DIR / "manifest.json"

_state: dict[str, str] = {}


def source_path(module: str) -> Path:
    return ROOT.joinpath(*module.split(".")).with_suffix(".py")


def source_hashes() -> dict[str, str]:
    return {m: hashlib.sha256(source_path(m).read_bytes()).hexdigest() for m in MODULES}


def interpreter_tag() -> str:
    return f"{sys.implementation.cache_tag}-{sys.platform}-{platform.machine()}"


def _check() -> str:
    """'' when the build is current, else why not."""
    if os.environ.get("SPERO_SIM_NATIVE", "1") == "0":
        return "off (SPERO_SIM_NATIVE=0)"
    try:
        manifest = json.loads(MANIFEST.read_text())
    except (OSError, ValueError):
        return "not built (scripts/build_sim_native.py)"
    if manifest.get("interpreter") != interpreter_tag():
        return f"built for {manifest.get('interpreter')}, not {interpreter_tag()}"
    try:
        current = source_hashes()
    except OSError as exc:
        return f"a source is unreadable: {exc}"
    stale = [m for m in MODULES if manifest.get("sources", {}).get(m) != current[m]]
    if stale:
        return f"stale ({', '.join(stale)} changed since the build: scripts/build_sim_native.py)"
    return ""


def activate(package: str, path: list[str]) -> None:
    """Put the compiled modules of ``package`` (its ``__path__``) ahead of its sources, if the build is current."""
    if "why" not in _state:
        _state["why"] = _check()
        if not _state["why"]:
            sys.path.append(str(LIB_DIR))  # mypyc's shared runtime module of the group lives at the top level
    if not _state["why"]:
        path.insert(0, str(LIB_DIR.joinpath(*package.split("."))))


def status() -> str:
    """'native (mypyc): <modules>' or 'pure Python: <why>' for what this process imported."""
    why = _state.get("why", _check())
    if why:
        return f"pure Python: {why}"
    loaded = [m for m in MODULES if not str(getattr(sys.modules.get(m), "__file__", ".py")).endswith(".py")]
    return f"native (mypyc): {', '.join(loaded) if loaded else 'none imported yet'}"
