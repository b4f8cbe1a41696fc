"""The daemon's TOML configuration: ``load_config(path)`` / ``parse_config(data, source)`` -> ``Config``.

Every problem is reported at once as ``spero_onboard.errors.ConfigError(problems)``, each naming its key,
the expected form and the fix. See README.md.
"""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path
from typing import Any

from spero_onboard.config.loader import parse_into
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
    "parse_config",
]


def parse_config(data: dict[str, Any], source: str = "<config>") -> Config:
    """``data`` (a parsed TOML document) as a ``Config``; raises ConfigError listing every problem."""
    problems: list[str] = []
    config = parse_into(Config, data, "", problems)
    if config is None or problems:
        raise ConfigError([f"{source}: {p}" for p in problems] or [f"{source}: invalid configuration"])
    return config


def load_config(path: str | Path) -> Config:
    """Read and validate the TOML file at ``path``; raises ConfigError (unreadable file, bad TOML, or values)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError([f"{p}: cannot read the file: {exc.strerror or exc}"]) from exc
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError([f"{p}: not UTF-8 text: {exc}"]) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError([f"{p}: not valid TOML: {exc}"]) from exc
    return parse_config(data, str(p))


def config_hash(path: str | Path) -> str:
    """sha256 of the config file's bytes (hex): logged, in the heartbeat telemetry and ground health."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
