"""``[ground]``: the zenoh ground link's endpoints, key and timeouts (SPEC section 9, docs/ground.md)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/.+")
_HOSTPORT_RE = re.compile(r"^(tcp|udp|tls|quic|ws)/(\[[0-9a-fA-F:]+\]|[^:/\[\]]+):(\d+)$")

MIN_KEY_BYTES = 16


@dataclass(frozen=True, slots=True)
class GroundConfig:
    """The ``[ground]`` table. Absent table = ground link off.

    ``scouting`` false (the default) turns zenoh's multicast and gossip scouting off: peers are found
    only through ``connect``/``listen``. ``key_file`` holds the shared HMAC-SHA256 key (at least 16
    bytes; surrounding whitespace is stripped); without it every ground command is refused (telemetry
    still flows). A command's nonce is its sender's wall-clock time in ns: accepted only when strictly
    newer than the last one accepted from that sender and within ``replay_window_s`` of the receiver's
    clock.
    """

    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    listen: tuple[str, ...] = ()
    scouting: bool = False
    key_file: str = ""
    reply_timeout_s: float = 2.0
    replay_window_s: float = 10.0
    vehicle: str = ""  # empty = the config's top-level ``vehicle``

    def validate(self) -> list[str]:
        problems: list[str] = []
        for key, endpoints in (("connect", self.connect), ("listen", self.listen)):
            for ep in endpoints:
                if not _ENDPOINT_RE.match(ep):
                    problems.append(f"ground.{key}: {ep!r} is not a zenoh endpoint; expected e.g. 'tcp/127.0.0.1:7447'")
                    continue
                m = _HOSTPORT_RE.match(ep)
                if m is not None and not 0 < int(m.group(3)) < 65536:
                    problems.append(f"ground.{key}: {ep!r}: port must be 1..65535")
        if not self.connect and not self.listen and not self.scouting:
            problems.append("ground: with scouting off, give at least one `connect` or `listen` endpoint")
        if not self.reply_timeout_s > 0:
            problems.append(f"ground.reply_timeout_s: must be > 0, got {self.reply_timeout_s}")
        if not self.replay_window_s > 0:
            problems.append(f"ground.replay_window_s: must be > 0, got {self.replay_window_s}")
        if self.vehicle and not re.fullmatch(r"[A-Za-z0-9_\-]+", self.vehicle):
            problems.append(f"ground.vehicle: {self.vehicle!r} must be letters, digits, '_' or '-' (a zenoh key chunk)")
        if self.key_file:
            try:
                load_key(self.key_file)
            except ValueError as exc:
                problems.append(f"ground.key_file: {exc}")
        return problems


def load_key(path: str | Path) -> bytes:
    """The shared HMAC key from a file (whitespace stripped). Raises ValueError naming the problem."""
    p = Path(path)
    try:
        key = p.read_bytes().strip()
    except OSError as exc:
        raise ValueError(f"{p}: cannot read the key file: {exc.strerror or exc}") from exc
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"{p}: key is {len(key)} bytes, need at least {MIN_KEY_BYTES}")
    return key


def ground_from_toml(path: str | Path) -> tuple[str, GroundConfig]:
    """``(vehicle, [ground])`` from a daemon config file, for the operator tools. Raises ConfigError.

    Only these keys are read (with the shared loader's rules), so the tools work with any daemon
    config; the full validation is ``spero-onboard check-config``."""
    import tomllib

    from spero_onboard.config.loader import parse_into
    from spero_onboard.errors import ConfigError

    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError([f"{p}: cannot read the config: {exc}"]) from exc
    vehicle = data.get("vehicle", "spero1")
    table = data.get("ground", {})
    problems: list[str] = []
    if not isinstance(vehicle, str):
        problems.append(f"vehicle: expected a string, got {vehicle!r}")
    if not isinstance(table, dict):
        problems.append("ground: expected a table")
        table = {}
    cfg = parse_into(GroundConfig, table, "ground", problems)
    if cfg is None or problems:
        raise ConfigError([f"{p}: {m}" for m in problems])
    return (cfg.vehicle or str(vehicle)), cfg
