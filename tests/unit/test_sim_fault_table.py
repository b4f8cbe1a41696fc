"""The fault table of docs/sim-results.md ("Faults: the bounds each must respect") as bench/scenarios.py prints
it (sim/report.py ``fault_table_row``): each column from report.json's ``fault_metrics``, on small reports."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from sim.report import FAULT_TABLE_HEADER, fault_table_row

pytestmark = pytest.mark.unit
DOCS = Path(__file__).resolve().parents[2] / "docs" / "sim-results.md"


def _report(scenario: str, profile: str, passed: bool, **fault_metrics: float | None) -> dict[str, Any]:
    metrics: dict[str, float | None] = {
        "uncontrolled_s": 0.02,
        "uncontrolled_excursion_m": 0.0004,
        "uncontrolled_yaw_excursion_rad": 0.0,
        "restarts": 0.0,
        "max_yaw_error_rad": 0.0411,
        "max_altitude_error_m": 0.1073,
        "kill_to_motors_off_s": math.nan,
    }
    metrics.update(fault_metrics)
    report = {"scenario": scenario, "passed": passed, "profile": {"name": profile}, "fault_metrics": metrics}
    return json.loads(json.dumps(report))  # as bench/scenarios.py reads it: report.json, NaN included


def test_the_header_is_the_docs_table_header() -> None:
    lines = DOCS.read_text().splitlines()
    head, rule = FAULT_TABLE_HEADER.splitlines()
    assert head in lines
    assert lines[lines.index(head) + 1] == rule


def test_rows_in_the_docs_columns() -> None:
    crash = _report(
        "daemon-crash",
        "room",
        True,
        uncontrolled_s=1.0705,
        uncontrolled_excursion_m=0.02841,
        uncontrolled_yaw_excursion_rad=0.0021,
        restarts=1.0,
        max_yaw_error_rad=0.037,
    )
    assert fault_table_row(crash) == "| `daemon-crash` | PASSED | 1.07 | 0.0284 / 0.0021 | 1 | 0.0370 / 0.1073 | — |"
    kill = _report("kill", "room", False, kill_to_motors_off_s=0.14, max_altitude_error_m=0.0691)
    assert fault_table_row(kill) == "| `kill` | FAILED | 0.02 | 0.0004 / 0.0000 | 0 | 0.0411 / 0.0691 | 0.14 |"
    # a scenario flying another world is named with it; a metric missing or null is a dash, not a number
    ideal = _report("trimmed-forward", "ideal", True, max_yaw_error_rad=None, kill_to_motors_off_s=None)
    assert fault_table_row(ideal) == (
        "| `trimmed-forward` (ideal) | PASSED | 0.02 | 0.0004 / 0.0000 | 0 | — / 0.1073 | — |"
    )
    n_columns = FAULT_TABLE_HEADER.splitlines()[0].count("|")
    assert all(fault_table_row(r).count("|") == n_columns for r in (crash, kill, ideal))
