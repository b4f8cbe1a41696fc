"""One exception hierarchy for the whole daemon (in the style of aiomqtt / aioesphomeapi)."""

from __future__ import annotations


class SperoError(Exception):
    """Base of every error spero-onboard raises on purpose."""


class ConfigError(SperoError):
    """A configuration problem. ``problems`` lists every one, each naming its key and the fix."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = list(problems)
        super().__init__("invalid configuration:\n" + "\n".join(f"  - {p}" for p in self.problems))


class LinkError(SperoError):
    """A connection to an FC, the mocap source or the ground link failed or was lost."""


class ProtocolError(SperoError):
    """Bytes from a peer did not follow its wire protocol (the message names source and reason)."""


class StabilityError(SperoError):
    """Controller gains failed a stability check; the message names the inequality or root."""


class RefusedError(SperoError):
    """A command was refused; ``reason`` says why, in words for the operator."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)
