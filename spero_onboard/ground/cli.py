"""``spero-onboard ground watch``: the operator's live view of state and health over zenoh."""

from __future__ import annotations

import argparse
import dataclasses
import queue
import sys
from typing import Any

from spero_onboard.errors import ConfigError, LinkError
from spero_onboard.ground.config import GroundConfig, ground_from_toml
from spero_onboard.ground.link import GroundClient, Telemetry

EXIT_NO_DATA = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="daemon config (TOML): vehicle and [ground] endpoints")
    parser.add_argument("--connect", action="append", help="zenoh endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    parser.add_argument("--listen", action="append", help="zenoh endpoint to listen on (repeatable)")
    parser.add_argument("--vehicle", help="key space spero/<vehicle>/... (default spero1 or the config's)")
    parser.add_argument("--count", type=int, help="exit after N messages")
    parser.add_argument("--timeout", type=float, help="exit 2 if no message arrives for this many seconds")
    parser.add_argument("--all", action="store_true", help="also show pose and events")


def resolve(args: argparse.Namespace) -> tuple[str, GroundConfig]:
    """Config file first, then command-line overrides."""
    vehicle, cfg = ground_from_toml(args.config) if args.config else ("spero1", GroundConfig())
    connect = tuple(args.connect) if args.connect else cfg.connect
    listen = tuple(args.listen) if args.listen else cfg.listen
    if args.connect and not args.listen:
        listen = ()
    cfg = dataclasses.replace(cfg, connect=connect, listen=listen)
    problems = cfg.validate()
    if problems:
        raise ConfigError(problems)
    return (args.vehicle or vehicle), cfg


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3f}"
    if isinstance(value, dict):
        return "{" + " ".join(f"{k}={_fmt(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ",".join(_fmt(v) for v in value) + "]"
    return str(value)


def format_line(msg: Telemetry) -> str:
    """One line per update: ``state`` as name(number) and reason, the rest as key=value."""
    b = msg.body
    t = b.get("t_s")
    head = f"t={t:.2f}" if isinstance(t, int | float) else "t=?"
    if msg.topic == "state":
        return f"{head} state {b.get('state')}({b.get('state_num')}) {b.get('reason', '')}".rstrip()
    rest = " ".join(f"{k}={_fmt(v)}" for k, v in b.items() if k not in ("schema", "t_s"))
    return f"{head} {msg.topic} {rest}"


def run(args: argparse.Namespace) -> int:
    try:
        vehicle, cfg = resolve(args)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return EXIT_NO_DATA
    topics = ("state", "health", "pose", "events") if args.all else ("state", "health", "events")
    seen = 0
    try:
        with GroundClient.from_config(cfg, vehicle) as client, client.telemetry(topics) as q:
            print(f"watching spero/{vehicle}/ via {', '.join(cfg.connect or cfg.listen)}", file=sys.stderr)
            while args.count is None or seen < args.count:
                try:
                    msg = q.get(timeout=args.timeout)
                except queue.Empty:
                    print(f"no telemetry for {args.timeout} s", file=sys.stderr)
                    return EXIT_NO_DATA
                print(format_line(msg), flush=True)
                seen += 1
    except LinkError as exc:
        print(exc, file=sys.stderr)
        return EXIT_NO_DATA
    except KeyboardInterrupt:
        pass
    return 0
