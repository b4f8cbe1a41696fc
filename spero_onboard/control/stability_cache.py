"""The start-up stability check, cached by what decides it (issue 16, start-up).

``check_cascaded_cached(...)`` has the signature of ``control.stability.check_cascaded`` and runs it
(Routh–Hurwitz and the sampled closed-loop roots, with numpy: most of the daemon's import time) unless the
same check passed before. The key is a sha256 of the loop's gains, plant constant, rate, delay, actuator lag,
target (the margin) and name, the package version, and the bytes of ``stability.py`` and
``stability_target.py``, so a change to the check's definition (its margin, its model) is a new key. Only a
pass is cached: failing gains raise StabilityError, with its message, every time. The cache is one small file
(``stability.ok``, the key of the last pass) beside the daemon's state file (systemd's StateDirectory), written
atomically; a missing, unreadable or unwritable file just means the check runs.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

from spero_onboard import __version__
from spero_onboard.control.gains import CascadedGains
from spero_onboard.control.stability_target import DEFAULT_TARGET, StabilityTarget

_HERE = Path(__file__).resolve().parent
STABILITY_SOURCES = (_HERE / "stability.py", _HERE / "stability_target.py")  # the check's definition
CACHE_NAME = "stability.ok"


def cache_key(
    gains: CascadedGains,
    eta: float,
    rate_hz: float,
    delay_ticks: int,
    lag_s: float,
    *,
    target: StabilityTarget,
    loop_name: str,
) -> str:
    """What decides the check's verdict, hashed (floats by their exact repr)."""
    try:
        code = hashlib.sha256(b"".join(p.read_bytes() for p in STABILITY_SOURCES)).hexdigest()
    except OSError:
        code = "unreadable"  # never equal to a stored key made from the source
    text = repr((gains, eta, rate_hz, delay_ticks, lag_s, target, loop_name, __version__, code))
    return hashlib.sha256(text.encode()).hexdigest()


class CachedStabilityCheck:
    """``check_cascaded`` with its passes remembered in ``cache_dir`` (None: never cached)."""

    def __init__(self, cache_dir: Path | None) -> None:
        self.path = None if cache_dir is None else cache_dir / CACHE_NAME
        self.hit = False  # the last call was answered from the cache

    def __call__(
        self,
        gains: CascadedGains,
        eta: float,
        rate_hz: float,
        delay_ticks: int,
        lag_s: float,
        *,
        target: StabilityTarget = DEFAULT_TARGET,
        loop_name: str = "yaw",
    ) -> None:
        key = cache_key(gains, eta, rate_hz, delay_ticks, lag_s, target=target, loop_name=loop_name)
        if self.path is not None:
            with contextlib.suppress(OSError, UnicodeDecodeError):
                if self.path.read_text().strip() == key:
                    self.hit = True
                    return
        self.hit = False
        from spero_onboard.control.stability import check_cascaded  # numpy: only when the cache has no answer

        check_cascaded(gains, eta, rate_hz, delay_ticks, lag_s, target=target, loop_name=loop_name)  # may raise
        if self.path is not None:
            tmp = self.path.with_name(self.path.name + ".tmp")
            with contextlib.suppress(OSError):
                tmp.write_text(key + "\n")
                os.replace(tmp, self.path)
