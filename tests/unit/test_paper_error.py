"""The paper's error, one definition (spero_onboard/analysis/paper_error.py) for the sim's report and for
`spero-onboard plot`: the measured pose against the pilot's command — level roll and pitch while FC2 flies as a
multicopter, FC2's attitude setpoint in FW and its transitions, nothing known while its VTOL state is not.
The report cuts its phases with the plot's function (analysis/phases.py): made-up records here; the real
flight's agreement is tests/sim/test_plot_flight_logs.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.plots import flight_from_sim
from sim.record import COLUMNS, SimRecord
from sim.report import hover_rmse, measured_errors, phase_of_ticks, rmse_by_phase, rmse_by_state
from spero_onboard.analysis.flight_plots import rmse_table
from spero_onboard.analysis.paper_error import commanded_attitude, paper_errors, rmse, wrap_rad
from spero_onboard.core.states import FlightState, VtolMode

pytestmark = pytest.mark.unit
S = FlightState
MC, FW, TO_FW, UNDEFINED = int(VtolMode.MC), int(VtolMode.FW), int(VtolMode.TRANSITION_TO_FW), 0


def test_roll_and_pitch_are_against_level_in_mc_and_fc2s_setpoint_otherwise() -> None:
    sp = np.array([[0.1, -0.2, 1.0]] * 4)
    got = commanded_attitude(sp, [MC, FW, TO_FW, UNDEFINED])
    assert got[0].tolist() == [0.0, 0.0, 1.0]  # MC: level, FC2's yaw setpoint
    assert got[1].tolist() == [0.1, -0.2, 1.0]  # FW and its transitions: FC2's own setpoint
    assert got[2].tolist() == [0.1, -0.2, 1.0]
    assert math.isnan(got[3][0])  # VTOL state unknown: no command known
    assert math.isnan(got[3][1])
    assert got[3][2] == 1.0
    assert sp[0].tolist() == [0.1, -0.2, 1.0]  # the caller's array untouched


def test_the_error_is_measured_minus_commanded_wrapped() -> None:
    pos = [[1.0, 2.0, -3.0], [0.0, 0.0, math.nan]]
    att = [[0.05, -0.03, math.pi - 0.01], [0.0, 0.0, 0.0]]
    sp_pos = [[0.9, 2.5, -3.0], [0.0, 0.0, -1.0]]
    sp_att = [[0.2, 0.2, -math.pi + 0.01], [0.0, 0.0, 0.0]]
    e = paper_errors(pos, att, sp_pos, sp_att, [MC, MC])
    assert e["x_m"][0] == pytest.approx(0.1)
    assert e["y_m"][0] == pytest.approx(-0.5)
    assert e["roll_rad"][0] == pytest.approx(0.05)  # level, not FC2's 0.2 rad
    assert e["pitch_rad"][0] == pytest.approx(-0.03)
    assert e["yaw_rad"][0] == pytest.approx(-0.02)  # the short way round
    assert math.isnan(e["z_m"][1])  # occluded: no error
    assert wrap_rad([math.pi, -math.pi]).tolist() == [-math.pi, -math.pi]
    with pytest.raises(ValueError, match="same length"):
        paper_errors(pos, att, sp_pos[:1], sp_att, [MC, MC])
    with pytest.raises(ValueError, match="same length"):
        commanded_attitude(sp_att, [MC])


def test_rmse_leaves_out_what_is_not_finite() -> None:
    assert rmse([3.0, 4.0, math.nan]) == pytest.approx(math.sqrt(12.5), abs=1e-5)
    assert rmse([math.nan]) is None
    assert rmse([]) is None


DT = 0.1
#: (seconds, state, landed, climb stick, vtol state): lift-off, climb, hover, forward transition and flight with
#: FC2 in FW, back, hover, descend, touchdown
SCRIPT = [
    (2.0, S.VTOL, True, 0.0, MC),
    (3.0, S.VTOL, False, 0.5, MC),
    (6.0, S.VTOL, False, 0.0, MC),
    (2.0, S.ROTOR_DECELERATION, False, 0.0, MC),
    (4.0, S.FORWARD_FLIGHT, False, 0.0, FW),
    (2.0, S.ROTOR_ACCELERATION, False, 0.0, MC),
    (3.0, S.VTOL, False, 0.0, MC),
    (2.0, S.VTOL, False, -0.5, MC),
    (1.0, S.VTOL, True, 0.0, MC),
]


def _record() -> SimRecord:
    """A made-up record: the mocap's roll 0.01 rad off level and 0.03 rad off FC2's setpoint, x 1 cm off."""
    rec = SimRecord(scenario="made-up", seed=0)
    k = 0
    for dur, state, landed, climb, vtol in SCRIPT:
        for _ in range(round(dur / DT)):
            row = dict.fromkeys(COLUMNS, 0.0)
            row.update(
                t_s=k * DT,
                state=float(state),
                landed=1.0 if landed else 0.0,
                climb_stick=climb,
                vtol_state=float(vtol),
                mocap_x_m=0.01,
                mocap_roll_rad=0.01,
                sp_roll_rad=-0.02,
                x_m=0.5,  # the truth is not what the paper measured
                roll_rad=0.5,
            )
            rec.rows.append(tuple(row[c] for c in COLUMNS))
            k += 1
    return rec


def test_the_report_measures_the_mocap_against_the_pilots_command() -> None:
    rec = _record()
    e = measured_errors(rec)
    vtol = np.asarray(rec.column("vtol_state"))
    assert np.allclose(e["x_m"], 0.01)
    assert np.allclose(e["roll_rad"][vtol == MC], 0.01)
    assert np.allclose(e["roll_rad"][vtol == FW], 0.03)
    by_state = rmse_by_state(rec)
    assert by_state["FORWARD_FLIGHT"]["roll_rad"] == pytest.approx(0.03)
    assert by_state["VTOL"]["roll_rad"] == pytest.approx(0.01)


def test_the_report_cuts_the_plots_phases() -> None:
    rec = _record()
    ticks = phase_of_ticks(rec)
    runs = [ph for i, ph in enumerate(ticks) if ph is not None and (i == 0 or ticks[i - 1] != ph)]
    assert runs == ["a_takeoff", "b_vtol", "c_forward_transition", "d_forward_flight", "e_backward_transition",
                    "f_landing"]  # fmt: skip
    t = rec.column("t_s")
    first = {ph: t[ticks.index(ph)] for ph in runs}
    assert first["a_takeoff"] == pytest.approx(2.0)  # lift-off
    assert first["b_vtol"] == pytest.approx(4.9 + 3.0)  # the climb stick centred for 3 s
    assert first["f_landing"] == pytest.approx(19.0)  # all the VTOL after the backward transition
    assert hover_rmse(rec)["duration_s"] == pytest.approx(11.0 - 7.9)
    # and the plot of the same record: the same figures, phase by phase and state by state
    table = rmse_table(flight_from_sim(rec))
    by_phase = rmse_by_phase(rec)
    assert [p["phase"] for p in table["phases"]] == [name[0] for name in by_phase]
    for p in table["phases"]:
        want = by_phase[next(n for n in by_phase if n[0] == p["phase"])]
        assert {k: p[k] for k in want if k != "duration_s"} == {k: v for k, v in want.items() if k != "duration_s"}
    assert table["states"] == rmse_by_state(rec)
