"""FC2's stick reading is kept between calls while its channels, parameters and gains stay the same
(``Fc2Board.sticks``): after any sequence of RC updates and parameter changes it equals a fresh computation."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.px4.fc2 import Fc2Board
from sim.px4.params import ParamStore, default_params_path, load_params_file

pytestmark = pytest.mark.unit

_CHANNELS = st.lists(st.integers(900, 2100), min_size=0, max_size=16).map(tuple)
_STEP = st.one_of(
    st.tuples(st.just("rc"), _CHANNELS),
    st.tuples(st.just("same rc"), st.none()),
    st.tuples(st.sampled_from(["RC_MAP_PITCH", "RC_MAP_ROLL", "RC_MAP_THROTTLE", "RC_MAP_YAW"]), st.integers(0, 18)),
)


@settings(max_examples=150, deadline=None)
@given(steps=st.lists(_STEP, min_size=1, max_size=12))
def test_sticks_equal_a_fresh_reading_after_any_rc_and_parameter_changes(steps: list[tuple[str, object]]) -> None:
    board = Fc2Board(port=None, params=ParamStore(load_params_file(default_params_path("fc2"))))
    for what, value in steps:
        if what == "rc":
            assert isinstance(value, tuple)
            board.set_rc(value)
        elif what == "same rc":
            board.set_rc(board.rc_channels_us)  # equal values in a new tuple
        else:
            board.params.set(what, float(value))  # type: ignore[arg-type]
        got = board.sticks()
        assert board.sticks() is got  # nothing changed in between: the kept reading
        board._sticks_for = None
        assert board.sticks() == got
