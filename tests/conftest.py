"""Shared fixtures. Every test's traffic stays on loopback: the guard below fails a test that tries to
send to any other address (multicast, broadcast or a real host), so the policy is enforced, not hoped for."""

from __future__ import annotations

import ipaddress
import os
import socket
from collections.abc import Iterator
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


#: this process's cores before an xdist worker took its share (``all_cores`` gives them back to one test)
_ALL_CORES: set[int] = set(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else set()


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist (``./scripts/test`` runs a worker per core) each worker takes its own share of the
    machine's cores, so that two workers' flights never pin their daemons to the same core and poll against each
    other: sim/world.py pins and polls only with two cores of its own; on one, the runner and the daemon block in
    turn, as a campaign's flights sharing cores do (the same flight either way, tests/sim/test_sim_campaign.py).
    Without xdist nothing changes."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    if not worker.startswith("gw") or not _ALL_CORES:
        return
    cores = sorted(_ALL_CORES)
    n = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    i = int(worker[2:])
    os.sched_setaffinity(0, set(cores[i::n]) if n <= len(cores) else {cores[i % len(cores)]})


@pytest.fixture
def all_cores() -> Iterator[set[int]]:
    """Every core the suite started with, for one test that needs two of its own (a flight whose runner and
    daemon each poll on a core: what ``spero-onboard sim`` does); under xdist the other workers go on meanwhile,
    which only slows it. Gives the worker's share back afterwards."""
    if not _ALL_CORES:
        yield set()
        return
    mine = os.sched_getaffinity(0)
    os.sched_setaffinity(0, _ALL_CORES)
    try:
        yield set(_ALL_CORES)
    finally:
        os.sched_setaffinity(0, mine)
