"""The daemon's TOML configuration: ``load_config(path)`` / ``parse_config(data, source)`` -> ``Config``.

Every problem is reported at once as ``spero_onboard.errors.ConfigError(problems)``, each naming its key,
the expected form and the fix. See README.md.
"""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path
from typing import Any

from spero_onboard.config.loader import parse_best_effort
from spero_onboard.config.schema import (
    Config,
    DaemonConfig,
    GeofenceConfig,
    LinkConfig,
    PreflightConfig,
    RcConfig,
    SimConfig,
)
from spero_onboard.errors import ConfigError

__all__ = [
    "Config",
    "DaemonConfig",
    "GeofenceConfig",
    "LinkConfig",
    "PreflightConfig",
    "RcConfig",
    "SimConfig",
    "config_hash",
    "load_config",
    "load_config_all",
    "parse_config",
    "parse_config_all",
    "parse_config_bytes",
]


def parse_config_all(data: dict[str, Any], source: str = "<config>") -> tuple[Config | None, list[str]]:
    """``data`` (a parsed TOML document) checked completely: ``(config, problems)``, every problem of the
    file at once (a section with a wrong value still has its other values checked). With problems the
    config is a best-effort stand-in (wrong values replaced by defaults) for further checks only, or None."""
    problems: list[str] = []
    config = parse_best_effort(Config, data, "", problems)
    return config, [f"{source}: {p}" for p in problems]


def parse_config(data: dict[str, Any], source: str = "<config>") -> Config:
    """``data`` (a parsed TOML document) as a ``Config``; raises ConfigError listing every problem."""
    config, problems = parse_config_all(data, source)
    if config is None or problems:
        raise ConfigError(problems or [f"{source}: invalid configuration"])
    return config


MAX_CONFIG_BYTES = 1 << 20  # a config file is a few KiB; anything over 1 MiB is refused unread


def parse_config_bytes(raw: bytes, source: str = "<config>") -> tuple[Config | None, list[str]]:
    """A config file's bytes checked completely, as ``parse_config_all`` (never raises: not UTF-8, bad
    TOML, nesting too deep or a file over ``MAX_CONFIG_BYTES`` is ``(None, [that problem])``)."""
    if len(raw) > MAX_CONFIG_BYTES:
        return None, [f"{source}: {len(raw)} bytes; a config file is at most {MAX_CONFIG_BYTES} bytes"]
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        return None, [f"{source}: not UTF-8 text: {exc}"]
    except tomllib.TOMLDecodeError as exc:
        return None, [f"{source}: not valid TOML: {exc}"]
    except RecursionError:
        return None, [f"{source}: not valid TOML: arrays or tables nested too deep"]
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        return None, [f"{source}: not valid TOML: {exc}"]
    return parse_config_all(data, source)


def load_config_all(path: str | Path) -> tuple[Config | None, list[str]]:
    """Read and check the TOML file at ``path``: ``(config, problems)`` as ``parse_config_all`` (an unreadable
    file or bad TOML: ``(None, [that problem])``)."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            raw = f.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        return None, [f"{p}: cannot read the file: {exc.strerror or exc}"]
    return parse_config_bytes(raw, str(p))


def load_config(path: str | Path) -> Config:
    """Read and validate the TOML file at ``path``; raises ConfigError (unreadable file, bad TOML, or values)."""
    config, problems = load_config_all(path)
    if config is None or problems:
        raise ConfigError(problems or [f"{path}: invalid configuration"])
    return config


def config_hash(path: str | Path) -> str:
    """sha256 of the config file's bytes (hex): logged, in the heartbeat telemetry and ground health."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
