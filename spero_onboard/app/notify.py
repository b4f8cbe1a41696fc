"""systemd's notify protocol (sd_notify), spoken directly on ``$NOTIFY_SOCKET``: READY, WATCHDOG, STATUS.

No libsystemd binding is needed: the protocol is one datagram of newline-separated ``KEY=VALUE`` lines
on an AF_UNIX socket (a path, or an abstract name written with a leading ``@``). Without
``NOTIFY_SOCKET`` (not started by systemd, tests, the sim) every call is a no-op that returns False.

The watchdog is fed only while the daemon's loops are healthy: ``Notifier.tick_healthy(now_s)`` is called
by the tick loop, and it sends ``WATCHDOG=1`` at half the interval systemd asked for (``$WATCHDOG_USEC``).
A hung loop stops calling it, so systemd kills and restarts the daemon.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


def _address(raw: str) -> str | bytes:
    if raw.startswith("@"):
        return b"\0" + raw[1:].encode()  # abstract namespace
    return raw


class Notifier:
    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        self._addr: str | bytes | None = _address(env["NOTIFY_SOCKET"]) if env.get("NOTIFY_SOCKET") else None
        self._sock: socket.socket | None = None
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        mine = not pid or pid == str(os.getpid())
        self.watchdog_interval_s: float | None = int(usec) / 1e6 if usec.isdigit() and int(usec) > 0 and mine else None
        self._last_ping_s: float | None = None
        self.sent = 0
        self.errors = 0

    @property
    def enabled(self) -> bool:
        return self._addr is not None

    def send(self, **fields: str) -> bool:
        """Send one notification; keys are upper-cased (ready="1" → READY=1)."""
        if self._addr is None:
            return False
        payload = "\n".join(f"{k.upper()}={v}" for k, v in fields.items()).encode()
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                self._sock.setblocking(False)
            self._sock.sendto(payload, self._addr)
        except OSError:
            self.errors += 1  # systemd gone or its socket full: never let this stop the daemon
            return False
        self.sent += 1
        return True

    def ready(self, status: str) -> bool:
        return self.send(ready="1", status=status)

    def status(self, text: str) -> bool:
        return self.send(status=text)

    def stopping(self, status: str) -> bool:
        return self.send(stopping="1", status=status)

    def tick_healthy(self, now_s: float) -> bool:
        """Called by a healthy loop; feeds the watchdog at half its interval. True when it pinged."""
        if self.watchdog_interval_s is None:
            return False
        if self._last_ping_s is not None and now_s - self._last_ping_s < self.watchdog_interval_s / 2.0:
            return False
        self._last_ping_s = now_s
        return self.send(watchdog="1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
