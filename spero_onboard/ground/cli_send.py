"""``spero-onboard ground send CMD``: one authenticated command, its reply printed.

Exit 0 accepted, 1 refused (the reason printed), 2 no answer within the timeout (or a setup error)."""

from __future__ import annotations

import argparse
import os
import socket
import sys

from spero_onboard.errors import ConfigError, LinkError
from spero_onboard.ground.cli import resolve
from spero_onboard.ground.config import load_key
from spero_onboard.ground.link import GroundClient
from spero_onboard.ground.protocol import GroundCommandKind

EXIT_ACCEPTED, EXIT_REFUSED, EXIT_NO_ANSWER = 0, 1, 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("cmd", choices=[k.value for k in GroundCommandKind], help="the command")
    parser.add_argument("--key-file", help="shared HMAC key (default: the config's ground.key_file)")
    parser.add_argument("--config", help="daemon config (TOML): vehicle and [ground] endpoints")
    parser.add_argument("--connect", action="append", help="zenoh endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    parser.add_argument("--listen", action="append", help="zenoh endpoint to listen on (repeatable)")
    parser.add_argument("--vehicle", help="key space spero/<vehicle>/... (default spero1 or the config's)")
    parser.add_argument("--timeout", type=float, help="seconds to wait for the reply (default: config, 2)")
    parser.add_argument("--sender", default=f"{socket.gethostname()}-{os.getpid()}", help="sender name")


def run(args: argparse.Namespace) -> int:
    try:
        vehicle, cfg = resolve(args)
        key_path = args.key_file or cfg.key_file
        if not key_path:
            raise ConfigError(["no key: give --key-file or set ground.key_file in the config"])
        try:
            key_bytes = load_key(key_path)
        except ValueError as exc:
            raise ConfigError([str(exc)]) from exc
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return EXIT_NO_ANSWER
    timeout_s = args.timeout if args.timeout is not None else cfg.reply_timeout_s
    try:
        with GroundClient(cfg.connect, cfg.listen, vehicle, cfg.scouting) as client:
            reply = client.send(GroundCommandKind(args.cmd), key_bytes, timeout_s, sender=args.sender)
    except LinkError as exc:
        print(exc, file=sys.stderr)
        return EXIT_NO_ANSWER
    if reply is None:
        print(f"{args.cmd}: no answer from spero/{vehicle} within {timeout_s} s", file=sys.stderr)
        return EXIT_NO_ANSWER
    if reply.accepted:
        print(f"{args.cmd}: accepted ({reply.reason})")
        return EXIT_ACCEPTED
    print(f"{args.cmd}: REFUSED: {reply.reason}")
    return EXIT_REFUSED
