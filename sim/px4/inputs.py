"""Compose the plant's inputs from both boards' outputs (PX4's output rules already applied there)."""

from __future__ import annotations

from sim.interfaces import PlantInputs
from sim.px4.fc1 import Fc1Outputs
from sim.px4.fc2 import Fc2Outputs


def merge_inputs(fc1_out: Fc1Outputs, fc2_out: Fc2Outputs, wing_flip_target_deg: float) -> PlantInputs:
    return PlantInputs(
        rotor_esc=fc1_out.rotor_esc,
        cb_throttle_left=fc1_out.cb_throttle_left,
        cb_throttle_right=fc1_out.cb_throttle_right,
        cb_tilt_left=fc1_out.cb_tilt_left,
        cb_tilt_right=fc1_out.cb_tilt_right,
        cop_rail=fc1_out.cop_rail,
        wing_flip_target_deg=wing_flip_target_deg,
        quad_throttle=fc2_out.quad_throttle,
        fw_elevator=fc2_out.fw_elevator,
    )
