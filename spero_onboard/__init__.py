"""spero-onboard: companion-computer flight software for the SPERO stopped-rotor VTOL UAV."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("spero-onboard")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
