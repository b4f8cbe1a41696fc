"""Two emulated PX4 boards speaking MAVLink 2 over UDP: FC1 (stop-rotor) and FC2 (standard VTOL)."""

from sim import native as _native

_native.activate("sim.px4", __path__)  # before the imports below: the compiled estimator and controllers when built

from sim.px4.fc1 import Fc1Board, Fc1Outputs  # noqa: E402 (after activate)
from sim.px4.fc2 import Fc2Board, Fc2Outputs, Fc2Setpoint  # noqa: E402 (after activate)
from sim.px4.inputs import merge_inputs  # noqa: E402 (after activate)
from sim.px4.params import (  # noqa: E402 (after activate: the compiled modules go first)
    ParamStore,
    default_params_path,
    load_params_file,
    parse_params_text,
)

__all__ = [
    "Fc1Board",
    "Fc1Outputs",
    "Fc2Board",
    "Fc2Outputs",
    "Fc2Setpoint",
    "ParamStore",
    "default_params_path",
    "load_params_file",
    "merge_inputs",
    "parse_params_text",
]
