"""FC1's outputs() returns its last result while nothing it depends on changed: check it against the
computation as first written (kept here), through random commands, arming, the kill switch, reboots and
parameter changes, called once or twice per step as the runner and the board's own step do."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.px4.fc1 import _PWM_DEFAULTS, Fc1Board, Fc1Outputs
from sim.px4.params import ParamStore, default_params_path, load_params_file

pytestmark = pytest.mark.unit


class Reference:
    """fc1.py's _pwm_float and outputs() before the cache, with their own held servo positions."""

    def __init__(self) -> None:
        self.held = [0.0, 0.0, -1.0]

    def outputs(self, b: Fc1Board) -> Fc1Outputs:
        p = b.params
        limits = [
            (p.get(f"PWM_MAIN_MIN{n}", d[0]), p.get(f"PWM_MAIN_MAX{n}", d[1]), p.get(f"PWM_MAIN_DIS{n}", d[2]))
            for n, d in enumerate(_PWM_DEFAULTS, start=1)
        ]
        active = b.outputs_active
        pwm = []
        for i in range(6):
            lo, hi, dis = limits[i]
            v = b.actuator_values[i]
            pwm.append(lo + (v + 1.0) * 0.5 * (hi - lo) if active and not math.isnan(v) else dis)
        vals: list[float] = []
        for i in range(6):
            lo, hi, _ = limits[i]
            if pwm[i] <= 0.0:
                vals.append(0.0 if i == 0 else -1.0 if i < 3 else self.held[i - 3])
                continue
            v = 2.0 * (pwm[i] - lo) / (hi - lo) - 1.0 if hi > lo else 0.0
            v = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
            if i >= 3:
                self.held[i - 3] = v
            vals.append(v)
        return Fc1Outputs(*vals)


value = st.one_of(st.just(math.nan), st.floats(-1.5, 1.5))
action = st.one_of(
    st.tuples(st.just("set"), st.tuples(*(value,) * 6)),
    st.tuples(st.just("arm"), st.booleans()),
    st.tuples(st.just("kill"), st.booleans()),
    st.tuples(st.just("reboot"), st.none()),
    st.tuples(st.just("param"), st.tuples(st.sampled_from(["PWM_MAIN_DIS4", "PWM_MAIN_MIN1", "PWM_MAIN_MAX6"]),
                                          st.sampled_from([0.0, 900.0, 1500.0, 2100.0]))),
    st.tuples(st.just("read"), st.integers(1, 3)),
)  # fmt: skip


@settings(max_examples=120, deadline=None)
@given(actions=st.lists(action, min_size=1, max_size=40))
def test_cached_outputs_equal_the_reference(actions: list[tuple[str, Any]]) -> None:
    board = Fc1Board(port=None, params=ParamStore(load_params_file(default_params_path("fc1"))))
    assert board.params.set("RC_MAP_KILL_SW", 7.0) is not None
    ref = Reference()
    rc = [1500] * 8
    board.set_rc(rc)
    for kind, arg in actions:
        if kind == "set":
            for i, v in enumerate(arg):
                if not math.isnan(v):
                    board.actuator_values[i] = max(-1.0, min(1.0, v))
        elif kind == "arm":
            board.armed = bool(arg)
        elif kind == "kill":
            rc[6] = 2000 if arg else 1000
            board.set_rc(rc)
        elif kind == "reboot":
            board.reboot(0.0, duration_s=0.0)
            board._reboot_until_s = None
        elif kind == "param":
            assert board.params.set(arg[0], arg[1]) is not None
        for _ in range(arg if kind == "read" else 1):
            assert board.outputs() == ref.outputs(board)
            assert board._held == ref.held
