"""``spero-onboard actuators test --config PATH ACTUATOR VALUE``: props-off bench test of one actuator set.

Refused (exit 1, with the reason) unless ``[daemon] props_off_confirmed = true`` and the vehicle is
disarmed-safe, read from the boards first: both links heard, FC2 (the quads) disarmed, and the main
rotor not turning (RAW_RPM, when FC1 reports it). Then one MAV_CMD_DO_SET_ACTUATOR goes to FC1 with
that set's value and NaN ("leave unchanged") for the others, and the COMMAND_ACK is awaited. PX4 latches
the value and drives the output only while FC1 is armed (props off!). Do not run it while the daemon owns
the links.

The set is put back afterwards, always (after ``--hold`` seconds, on Ctrl-C or SIGTERM too): to the value it
was found at, read before the test from FC1's own output (SERVO_OUTPUT_RAW, which PX4 streams at 10 Hz in
onboard mode, mapped back through FC1's PWM_MAIN_MINn/MAXn). While FC1 is disarmed PX4 outputs the disarmed
PWM, so the latched value cannot be read: the set is then put to the value the daemon itself commands on
arming (``resting_value``: motors stopped, the counterbalances tilted ``-z opposite``, the CoP rail
forward), and the command says so. ``--leave`` keeps the test value latched (and says that too).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import sys
import threading
import time
from collections.abc import Iterator

from spero_onboard.config import load_config
from spero_onboard.config.schema import Config
from spero_onboard.errors import ConfigError, LinkError
from spero_onboard.links.mavlink_port import MavlinkPort, load_signing_key
from spero_onboard.links.session import MAV_CMD_DO_SET_ACTUATOR, FcSession
from spero_onboard.px4.params import decode_param_value

SETS = ("rotor_esc", "cb_throttle_left", "cb_throttle_right", "cb_tilt_left", "cb_tilt_right", "cop_rail")
ROTOR_STILL_RAD_S = 1.0
WAIT_S = 5.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True)
    parser.add_argument("actuator", help=f"1..6 or one of {', '.join(SETS)}")
    parser.add_argument("value", type=float, help="-1..+1")
    parser.add_argument(
        "--hold", type=float, default=2.0, help="seconds to hold the test value before restoring the set (default 2)"
    )
    parser.add_argument("--leave", action="store_true", help="leave the test value latched on FC1 (no restore)")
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
    on_main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _interrupt) if on_main else None
    try:
        return _bench(cfg, fc1, fc2, index, args)
    finally:
        if on_main:
            signal.signal(signal.SIGTERM, old)
        fc1.port.close()
        fc2.port.close()


def _pump(fc1: FcSession, fc2: FcSession, until_s: float, done: object = None, outputs: _Outputs | None = None) -> None:
    while time.monotonic() < until_s:
        now = time.monotonic_ns()
        for s in (fc1, fc2):
            msgs = s.poll(now)
            if outputs is not None and s is fc1:
                outputs.take(msgs)
            s.service(now, 0, 3)
        if callable(done) and done():
            return
        time.sleep(0.01)


def resting_value(cfg: Config, index: int) -> float:
    """The value the daemon commands for set ``index`` (0-based) on arming (ARMED, SPEC section 4): the motors
    at their kill value (stopped), the tilt servos at ``-z opposite``, the CoP rail forward."""
    a = cfg.actuators
    if index < 3:
        return float(getattr(a, SETS[index]).kill)
    if index in (3, 4):
        return float(a.z_neg_opposite[index - 3])
    return float(a.cop_forward)


def found_value(
    cfg: Config, index: int, *, fc1_armed: bool, pwm_us: float | None, pwm_min: float | None, pwm_max: float | None
) -> tuple[float, str]:
    """What set ``index`` is at now, and how that is known: FC1's output mapped back to -1..+1 when FC1 is armed
    and its output and PWM range were read; otherwise the resting value (the latched value is unreadable)."""
    n = index + 1
    if (
        fc1_armed
        and pwm_us is not None
        and pwm_us > 0
        and pwm_min is not None
        and pwm_max is not None
        and (pwm_max > pwm_min)
    ):
        v = max(-1.0, min(1.0, 2.0 * (pwm_us - pwm_min) / (pwm_max - pwm_min) - 1.0))
        src = f"SERVO_OUTPUT_RAW; PWM_MAIN_MIN{n}/MAX{n} {pwm_min:.0f}/{pwm_max:.0f}"
        return v, f"FC1's output MAIN{n} = {pwm_us:.0f} us ({src})"
    rest = resting_value(cfg, index)
    why = (
        "FC1 is disarmed: PX4 outputs the disarmed PWM, the latched value cannot be read"
        if not fc1_armed
        else (f"FC1's output MAIN{n} or its PWM range was not read")
    )
    return rest, f"{why}; the value the daemon commands on arming"


class _Outputs:
    """What FC1 said that the restore needs: the latest SERVO_OUTPUT_RAW (port 0) as PWM per MAIN output, and
    parameter values, decoded by their type (PX4 sends an INT32 parameter's bits in the float field)."""

    def __init__(self) -> None:
        self.pwm_us: tuple[float, ...] | None = None
        self.params: dict[str, float] = {}

    def take(self, msgs: list[object]) -> None:
        for m in msgs:
            get_type = getattr(m, "get_type", None)
            kind = get_type() if callable(get_type) else ""
            if kind == "SERVO_OUTPUT_RAW" and int(getattr(m, "port", 0)) == 0:
                self.pwm_us = tuple(float(getattr(m, f"servo{i}_raw")) for i in range(1, 9))
            elif kind == "PARAM_VALUE":
                name = getattr(m, "param_id", "")
                name = name.decode("ascii", "replace") if isinstance(name, bytes) else str(name)
                try:
                    value = decode_param_value(float(getattr(m, "param_value", math.nan)), int(m.param_type))  # type: ignore[attr-defined]
                except (ValueError, TypeError):
                    continue
                self.params[name.rstrip("\x00")] = value


def _bench(cfg: Config, fc1: FcSession, fc2: FcSession, index: int, args: argparse.Namespace) -> int:
    outputs = _Outputs()
    start = time.monotonic()
    both_up = lambda: fc1.link_up(time.monotonic_ns()) and fc2.link_up(time.monotonic_ns())  # noqa: E731
    _pump(fc1, fc2, start + args.timeout, both_up, outputs)
    n = index + 1
    for name in (f"PWM_MAIN_MIN{n}", f"PWM_MAIN_MAX{n}"):
        fc1.request_param(name, time.monotonic_ns())
    params = outputs.params
    _pump(fc1, fc2, time.monotonic() + 1.0, lambda: f"PWM_MAIN_MAX{n}" in params and outputs.pwm_us is not None,
          outputs)  # fmt: skip
    _pump(fc1, fc2, time.monotonic() + 0.3, None, outputs)  # settle: armed flags, RAW_RPM, a fresh output
    why = vehicle_refusal(fc1, fc2, time.monotonic_ns())
    if why:
        print(why, file=sys.stderr)
        return 1
    name = SETS[index]
    pwm = outputs.pwm_us[index] if outputs.pwm_us is not None else None
    found, how = found_value(
        cfg,
        index,
        fc1_armed=fc1.telemetry.armed,
        pwm_us=pwm,
        pwm_min=params.get(f"PWM_MAIN_MIN{n}"),
        pwm_max=params.get(f"PWM_MAIN_MAX{n}"),
    )
    print(f"set {n} ({name}) found at {found:+.3f}: {how}")
    sent = restored = False
    try:
        sent = True  # from here the test value may be on FC1: whatever happens next, put the set back
        if not _set(fc1, fc2, index, args.value, args.timeout, outputs=outputs):
            return 1
        armed = "armed: the output moves" if fc1.telemetry.armed else "disarmed: PX4 outputs it once FC1 is armed"
        print(f"set {n} ({name}) = {args.value:+.3f} accepted by fc1 ({armed})")
        if args.leave:
            sent = False
            print(f"set {n} ({name}) LEFT at {args.value:+.3f} on FC1 (--leave): latched until changed or a reboot")
            return 0
        _pump(fc1, fc2, time.monotonic() + max(0.0, args.hold), None, outputs)
    except KeyboardInterrupt:
        print("interrupted: restoring the set", file=sys.stderr)
    finally:
        if sent:
            with _signals_held():
                restored = _set(fc1, fc2, index, found, args.timeout, outputs=outputs)
            if restored:
                print(f"set {n} ({name}) restored to {found:+.3f}")
            else:
                print(f"set {n} ({name}) NOT restored: FC1 did not accept {found:+.3f}", file=sys.stderr)
    return 0 if restored else 1


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Ctrl-C and SIGTERM wait while the set is being restored (a second Ctrl-C must not leave it latched)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # SIGTERM restores the set like Ctrl-C


def _set(
    fc1: FcSession, fc2: FcSession, index: int, value: float, timeout_s: float, *, outputs: _Outputs | None = None
) -> bool:
    values = [math.nan] * 6
    values[index] = value
    fc1.outcomes.clear()
    fc1.set_actuators((values[0], values[1], values[2], values[3], values[4], values[5]), time.monotonic_ns())
    _pump(fc1, fc2, time.monotonic() + timeout_s, lambda: bool(fc1.outcomes), outputs)
    outcome = next((o for o in fc1.outcomes if o.command == MAV_CMD_DO_SET_ACTUATOR), None)
    if outcome is None or not outcome.accepted:
        print(
            f"fc1 did not accept the actuator command: {outcome.describe() if outcome else 'no answer'}",
            file=sys.stderr,
        )
        return False
    return True
