"""How a ``DaemonCore`` is put together from a config: one place for the daemon (app/daemon.py) and for
replay (logs/replay.py), so a replayed core is built exactly as the flying one was."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from spero_onboard.app.core import DaemonCore
from spero_onboard.app.ports import InputRecorder
from spero_onboard.app.preflight import Preflight
from spero_onboard.app.state_file import StateFile
from spero_onboard.config.schema import Config, LinkConfig
from spero_onboard.control.stability_cache import CachedStabilityCheck
from spero_onboard.links.port import FcPort
from spero_onboard.links.session import FcSession
from spero_onboard.mocap.source import MocapSource
from spero_onboard.modes.core import FlightModeCore
from spero_onboard.px4.params import ParamSpec
from spero_onboard.relay.relay import MocapRelay

if TYPE_CHECKING:
    from spero_onboard.ground.link import GroundPort  # zenoh only when a ground link is opened


def fc_session(name: str, lc: LinkConfig, rpm_hz: float, port: FcPort) -> FcSession:
    """One FC as the daemon sees it, from its ``[fcN]`` table (``rpm_hz`` 0: RAW_RPM not asked for)."""
    return FcSession(
        name=name,
        port=port,
        system_id=lc.system_id,
        target_component=lc.target_component,
        heartbeat_hz=lc.heartbeat_hz,
        heartbeat_timeout_s=lc.heartbeat_timeout_s,
        command_retries=lc.command_retries,
        command_timeout_s=lc.command_timeout_s,
        rpm_hz=rpm_hz,
    )


def stability_check(cfg: Config) -> CachedStabilityCheck:
    """The start-up stability check, its passes cached beside the state file (``[daemon] state_file``)."""
    state = cfg.daemon.state_file
    return CachedStabilityCheck(Path(state).parent if state else None)


def build_core(
    cfg: Config,
    *,
    mocap: MocapSource,
    fc1_port: FcPort,
    fc2_port: FcPort,
    fc1_params: Sequence[ParamSpec],
    fc2_params: Sequence[ParamSpec],
    start_ns: int,
    recorder: InputRecorder,
    state_file: StateFile | None,
    dry_run: bool,
    version: str,
    config_hash: str,
    ground: GroundPort | None = None,
    wall_clock_s: Callable[[], float] | None = None,
) -> DaemonCore:
    """The daemon's core: the relay, both FC sessions (RAW_RPM asked of FC1 only), the flight-mode core
    (raises ``StabilityError`` for gains that fail the stability check) and the preflight with the boards'
    expected parameters."""
    preflight = Preflight(
        cfg.preflight,
        fc1_params,
        fc2_params,
        param_interval_s=cfg.px4.param_request_interval_s,
        param_retries=cfg.px4.param_retries,
    )
    return DaemonCore(
        cfg=cfg,
        mocap=mocap,
        relay=MocapRelay(cfg.mocap),
        fc1=fc_session("fc1", cfg.fc1, cfg.daemon.rpm_hz, fc1_port),
        fc2=fc_session("fc2", cfg.fc2, 0.0, fc2_port),
        modes=FlightModeCore(cfg.modes, cfg.control, cfg.actuators, cfg.physics, stability_check=stability_check(cfg)),
        preflight=preflight,
        start_ns=start_ns,
        ground=ground,
        dry_run=dry_run,
        recorder=recorder,
        state_file=state_file,
        version=version,
        config_hash=config_hash,
        wall_clock_s=wall_clock_s,
    )
