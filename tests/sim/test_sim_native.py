"""The compiled sim (sim/native.py: the plant, the Vicon emulator, the boards' IMU, estimator and MC controllers
built with mypyc) flies the flight its Python sources fly, to the bit: the same rows, events and link counters for a
seed, under ``room``, through take-off, VTOL and the first transition. Each flight runs in its own interpreter
(``SPERO_SIM_NATIVE`` picks the modules at import)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim import native

pytestmark = pytest.mark.sim

FLY = """
import dataclasses, hashlib, json, re, sys
from pathlib import Path
from sim import native
from sim.scenarios import SCENARIOS
from sim.world import World
sc = dataclasses.replace(SCENARIOS["bidirectional"](), duration_s=14.0)
w = World(sc, seed=3, work_dir=Path(sys.argv[1]), lift_feedforward=True)
rec = w.run(None)
# the daemon's start-up line names its config's hash, which covers the run's free ports: not the flight
events = [(t, who, re.sub(r"config [0-9a-f]{12}", "config <hash>", text)) for t, who, text in rec.events]
digest = hashlib.blake2b(repr((rec.rows, events)).encode(), digest_size=16).hexdigest()
print(json.dumps({"status": native.status(), "digest": digest, "rows": len(rec.rows),
                  "link": dict(w.mocap_link.counters()), "states": sorted({r[1] for r in rec.rows})}))
"""


def _fly(work: Path, native_on: bool) -> dict[str, object]:
    work.mkdir()
    env = {**os.environ, "SPERO_SIM_NATIVE": "1" if native_on else "0"}
    root = Path(native.__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, "-c", FLY, str(work)], env=env, capture_output=True, text=True, timeout=300, check=True
    )
    result: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def test_the_compiled_sim_flies_the_python_sims_flight_to_the_bit(tmp_path: Path) -> None:
    why = native._check() if os.environ.get("SPERO_SIM_NATIVE", "1") != "0" else "off"
    if why:
        pytest.skip(f"the compiled sim is not current here: {why}")
    compiled = _fly(tmp_path / "compiled", native_on=True)
    python = _fly(tmp_path / "python", native_on=False)
    assert str(compiled["status"]).startswith("native (mypyc): sim.plant, sim.px4.ekf")
    assert str(python["status"]).startswith("pure Python")
    assert len(compiled["states"]) >= 4  # type: ignore[arg-type]  (a flight that got somewhere: several states)
    assert compiled == {**python, "status": compiled["status"]}
