"""spero-onboard: companion-computer flight software for the SPERO stopped-rotor VTOL UAV."""

import time

IMPORTED_S = time.monotonic()  # the interpreter reached our code: start-up phase "main" (app/startup_phases.py)

# The one place the version is written: pyproject.toml reads it (``[tool.setuptools.dynamic]``), so the daemon
# knows it without importlib.metadata (a tenth of a second of its start on this machine).
__version__ = "0.1.0"

__all__ = ["IMPORTED_S", "__version__"]
