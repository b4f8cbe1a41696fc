"""``spero-onboard actuators test --config PATH ACTUATOR VALUE``: props-off bench test of one actuator set.

Refused (exit 1, with the reason) unless ``[daemon] props_off_confirmed = true`` and the vehicle is
disarmed-safe, read from the boards first: both links heard, FC2 (the quads) disarmed, and the main
rotor not turning (RAW_RPM, when FC1 reports it). Then one MAV_CMD_DO_SET_ACTUATOR goes to FC1 with
that set's value and NaN ("leave unchanged") for the others, and the COMMAND_ACK is awaited. With
``--hold S`` the set is returned to its kill value after S seconds. PX4 latches the value and drives the
output only while FC1 is armed (props off!). Do not run it while the daemon owns the links.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from spero_onboard.config import load_config
from spero_onboard.config.schema import Config
from spero_onboard.errors import ConfigError, LinkError
from spero_onboard.links.mavlink_port import MavlinkPort, load_signing_key
from spero_onboard.links.session import MAV_CMD_DO_SET_ACTUATOR, FcSession

SETS = ("rotor_esc", "cb_throttle_left", "cb_throttle_right", "cb_tilt_left", "cb_tilt_right", "cop_rail")
ROTOR_STILL_RAD_S = 1.0
WAIT_S = 5.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True)
    parser.add_argument("actuator", help=f"1..6 or one of {', '.join(SETS)}")
    parser.add_argument("value", type=float, help="-1..+1")
    parser.add_argument("--hold", type=float, default=0.0, help="seconds, then back to the kill value (0 = leave)")
    parser.add_argument("--timeout", type=float, default=WAIT_S, help="seconds to wait for the boards")


def actuator_index(text: str) -> int:
    """0-based index of the set named by number (1..6) or name; ValueError naming the choices."""
    if text.isdigit() and 1 <= int(text) <= 6:
        return int(text) - 1
    if text in SETS:
        return SETS.index(text)
    raise ValueError(f"actuator {text!r}: use 1..6 or one of {', '.join(SETS)}")


def refusal(cfg: Config, value: float) -> str:
    """Why the test must not run, from the config alone ("" = go on)."""
    if not cfg.daemon.props_off_confirmed:
        return "refused: set [daemon] props_off_confirmed = true once the props are off BOTH boards' motors"
    if not (math.isfinite(value) and -1.0 <= value <= 1.0):
        return f"refused: value {value} is outside -1..+1"
    return ""


def vehicle_refusal(fc1: FcSession, fc2: FcSession, now_ns: int) -> str:
    """Why the vehicle is not disarmed-safe ("" = safe)."""
    for s in (fc1, fc2):
        if not s.link_up(now_ns):
            return f"refused: no HEARTBEAT from {s.name} (system {s.system_id})"
    if fc2.telemetry.armed:
        return "refused: fc2 (quads) is armed; disarm it first"
    rotor = fc1.telemetry.rpm_rad_s(0, now_ns, 1.0)
    if rotor is not None and abs(rotor) > ROTOR_STILL_RAD_S:
        return f"refused: the main rotor turns at {rotor:.1f} rad/s"
    return ""


def _session(name: str, cfg: Config) -> FcSession:
    lc = cfg.fc1 if name == "fc1" else cfg.fc2
    key = load_signing_key(lc.signing_key_file) if lc.signing_key_file else None
    port = MavlinkPort(name, lc.url, lc.system_id, baud=lc.baud, signing_key=key, peer=lc.peer or None)
    return FcSession(
        name, port, lc.system_id, target_component=lc.target_component, rpm_hz=10.0 if name == "fc1" else 0
    )


def run(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(args.config)
        index = actuator_index(args.actuator)
    except ConfigError as exc:
        print("\n".join(exc.problems), file=sys.stderr)
        return 2
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    why = refusal(cfg, args.value)
    if why:
        print(why, file=sys.stderr)
        return 1
    try:
        fc1, fc2 = _session("fc1", cfg), _session("fc2", cfg)
    except LinkError as exc:
        print(f"refused: {exc}", file=sys.stderr)
        return 1
    try:
        return _bench(cfg, fc1, fc2, index, args)
    finally:
        fc1.port.close()
        fc2.port.close()


def _pump(fc1: FcSession, fc2: FcSession, until_s: float, done: object = None) -> None:
    while time.monotonic() < until_s:
        now = time.monotonic_ns()
        for s in (fc1, fc2):
            s.poll(now)
            s.service(now, 0, 3)
        if callable(done) and done():
            return
        time.sleep(0.01)


def _bench(cfg: Config, fc1: FcSession, fc2: FcSession, index: int, args: argparse.Namespace) -> int:
    start = time.monotonic()
    _pump(fc1, fc2, start + args.timeout, lambda: fc1.link_up(time.monotonic_ns()) and fc2.link_up(time.monotonic_ns()))
    _pump(fc1, fc2, time.monotonic() + 0.5)  # settle: armed flags, RAW_RPM
    why = vehicle_refusal(fc1, fc2, time.monotonic_ns())
    if why:
        print(why, file=sys.stderr)
        return 1
    if not _set(fc1, fc2, index, args.value, args.timeout):
        return 1
    name = SETS[index]
    armed = "armed: the output moves" if fc1.telemetry.armed else "disarmed: PX4 outputs it once FC1 is armed"
    print(f"set {index + 1} ({name}) = {args.value:+.3f} accepted by fc1 ({armed})")
    if args.hold > 0:
        _pump(fc1, fc2, time.monotonic() + args.hold)
        kill = getattr(cfg.actuators, name).kill
        if not math.isnan(kill) and _set(fc1, fc2, index, kill, args.timeout):
            print(f"set {index + 1} ({name}) back to its kill value {kill:+.3f}")
    return 0


def _set(fc1: FcSession, fc2: FcSession, index: int, value: float, timeout_s: float) -> bool:
    values = [math.nan] * 6
    values[index] = value
    fc1.outcomes.clear()
    fc1.set_actuators((values[0], values[1], values[2], values[3], values[4], values[5]), time.monotonic_ns())
    _pump(fc1, fc2, time.monotonic() + timeout_s, lambda: bool(fc1.outcomes))
    outcome = next((o for o in fc1.outcomes if o.command == MAV_CMD_DO_SET_ACTUATOR), None)
    if outcome is None or not outcome.accepted:
        print(
            f"fc1 did not accept the actuator command: {outcome.describe() if outcome else 'no answer'}",
            file=sys.stderr,
        )
        return False
    return True
