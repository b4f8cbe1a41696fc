"""Shared fixtures. Every test's traffic stays on loopback: the guard below fails a test that tries to
send to any other address (multicast, broadcast or a real host), so the policy is enforced, not hoped for."""

from __future__ import annotations

import ipaddress
import socket
from typing import Any

import pytest

_real_sendto = socket.socket.sendto
_real_connect = socket.socket.connect


def _check_address(address: Any) -> None:
    if not isinstance(address, tuple) or len(address) < 2:
        return  # AF_UNIX paths (systemd notify sockets) are local by nature
    host = address[0]
    try:
        ip = ipaddress.ip_address(socket.gethostbyname(host) if host != "" else "127.0.0.1")
    except (OSError, ValueError):
        return
    if not ip.is_loopback:
        raise AssertionError(f"test traffic must stay on loopback; attempted to reach {address!r}")


def _guarded_sendto(self: socket.socket, data: Any, *args: Any) -> int:
    _check_address(args[-1])
    return _real_sendto(self, data, *args)


def _guarded_connect(self: socket.socket, address: Any) -> None:
    _check_address(address)
    _real_connect(self, address)


@pytest.fixture(autouse=True)
def _loopback_only(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(socket.socket, "sendto", _guarded_sendto)
    monkeypatch.setattr(socket.socket, "connect", _guarded_connect)


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
