"""``modes.fw_request_speed_m_s``: FC2's FW request speed (the paper's hybrid limit) is checked against the
hysteresis below it and the wing's trim speed above it."""

from __future__ import annotations

import pytest

from spero_onboard.modes.config import ModesConfig

pytestmark = pytest.mark.unit


def test_defaults_request_fw_at_the_hybrid_limit_below_the_trim_speed() -> None:
    m = ModesConfig()
    assert m.validate() == []
    assert m.fw_request_speed_m_s == 10.0
    assert m.fw_request_speed_m_s - m.fw_trim_hysteresis_m_s > 0.0
    assert m.fw_request_speed_m_s <= m.fw_trim_speed_m_s


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"fw_request_speed_m_s": 0.0}, "modes.fw_request_speed_m_s: 0.0 must be > 0"),
        ({"fw_request_speed_m_s": 25.0}, "must be <= fw_trim_speed_m_s"),
        ({"fw_request_speed_m_s": 2.0}, "must be < fw_request_speed_m_s"),
        ({"fw_request_speed_m_s": float("nan")}, "modes.fw_request_speed_m_s: nan must be a finite number"),
    ],
)
def test_bad_fw_request_speed_is_named(kwargs: dict[str, float], needle: str) -> None:
    problems = ModesConfig(**kwargs).validate()  # type: ignore[arg-type]
    assert any(needle in p for p in problems), problems
