"""What ``run`` checks before it opens any connection, in one function that ``check-config`` runs too.

``startup_check(path)`` reads the config (every problem of the file at once: config/loader.py's best
effort), then, on what could be read, everything the daemon refuses to start with: the yaw gains'
stability at the configured rate (the flight-mode core's own check), the PX4 parameter files, the MAVLink
signing key files and the ground key file. ``spero-onboard run`` exits 2 with exactly these problems, and
``spero-onboard check-config`` prints exactly these and exits 2, so a file that passed its check cannot
be refused by the unit on the test day (``RestartPreventExitStatus=2``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from spero_onboard.config import load_config_all
from spero_onboard.config.schema import Config
from spero_onboard.errors import ConfigError, StabilityError


@dataclass(frozen=True, slots=True)
class StartupCheck:
    config: Config | None  # None when ``problems`` is not empty
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.problems


_CORE_SECTIONS = ("modes", "control", "actuators", "physics")  # what the flight-mode core is built from


def startup_problems(cfg: Config, source: str, known: tuple[str, ...] | list[str] = ()) -> list[str]:
    """Every start-up refusal of ``cfg`` beyond the file's own values, each naming its key. ``known``: the
    file's own problems; the stability check needs the core's sections valid and is skipped otherwise."""
    from spero_onboard.app.build import stability_check
    from spero_onboard.ground.config import load_key
    from spero_onboard.links.mavlink_port import load_signing_key
    from spero_onboard.modes.core import FlightModeCore
    from spero_onboard.px4.params import load_params

    problems: list[str] = []
    core_ok = not any(f"{source}: {section}." in p or f"{source}: {section}:" in p
                      for p in known for section in _CORE_SECTIONS)  # fmt: skip
    try:  # the same construction the daemon's build_core does: it refuses unstable gains
        if core_ok:
            # the daemon's own check, its pass cached beside the state file (no numpy on a restart)
            FlightModeCore(cfg.modes, cfg.control, cfg.actuators, cfg.physics, stability_check=stability_check(cfg))
    except StabilityError as exc:
        key = "control.yaw_gains_explicit" if cfg.control.yaw_gains_explicit else "control.yaw_gains"
        problems.append(
            f"{key}: {exc}; choose gains stable at control.loop_hz {cfg.control.loop_hz:g} "
            "(`spero-onboard gains check`, `gains tune`)"
        )
    except ConfigError as exc:
        problems += exc.problems
    for fc in (1, 2):
        try:
            load_params(cfg.px4.param_file(fc))
        except ConfigError as exc:
            problems += [f"px4.fc{fc}_params: {p}" for p in exc.problems]
    for name, lc in (("fc1", cfg.fc1), ("fc2", cfg.fc2)):
        if lc.signing_key_file:
            try:
                load_signing_key(lc.signing_key_file)
            except ConfigError as exc:
                problems += [f"{name}.signing_key_file: {p}" for p in exc.problems]
            except OSError as exc:
                problems.append(f"{name}.signing_key_file: {lc.signing_key_file}: cannot read: {exc.strerror or exc}")
    if cfg.ground is not None and cfg.ground.key_file:
        try:
            load_key(cfg.ground.key_file)
        except ValueError as exc:
            problems.append(f"ground.key_file: {exc}")
    return [f"{source}: {p}" for p in problems]


def startup_check(path: str | Path) -> StartupCheck:
    """Everything ``run`` refuses before it opens a connection, every problem at once."""
    cfg, problems = load_config_all(path)
    if cfg is not None:
        problems = problems + [p for p in startup_problems(cfg, str(path), problems) if p not in problems]
    return StartupCheck(cfg if not problems else None, tuple(problems))
