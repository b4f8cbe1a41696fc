"""``spero-onboard ground send CMD``: one authenticated command, its reply printed.

The command is signed with the operator's key (``--key-file`` or the config's ``ground.key_file``); its key
id is the file's name without ``.key`` unless ``--key-id`` says otherwise, and must be the name of the
same key in the vehicle's ``key_dir``. Exit 0 accepted, 1 refused (the reason printed), 2 no answer within
the timeout (or a setup error)."""

from __future__ import annotations

import argparse
import sys

from spero_onboard.errors import ConfigError, LinkError
from spero_onboard.ground.cli import resolve
from spero_onboard.ground.config import key_id_of, load_key
from spero_onboard.ground.link import GroundClient
from spero_onboard.ground.protocol import KEY_ID_RE, GroundCommandKind

EXIT_ACCEPTED, EXIT_REFUSED, EXIT_NO_ANSWER = 0, 1, 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("cmd", choices=[k.value for k in GroundCommandKind], help="the command")
    parser.add_argument("--key-file", help="this operator's HMAC key (default: the config's ground.key_file)")
    parser.add_argument("--key-id", help="the key's id on the vehicle (default: the key file's name without .key)")
    parser.add_argument("--config", help="operator config (TOML): vehicle, [ground] endpoints, key and TLS files")
    parser.add_argument("--connect", action="append", help="zenoh endpoint, e.g. tls/10.42.0.2:7447 (repeatable)")
    parser.add_argument("--listen", action="append", help="zenoh endpoint to listen on (repeatable)")
    parser.add_argument("--vehicle", help="key space spero/<vehicle>/... (default spero1 or the config's)")
    parser.add_argument("--timeout", type=float, help="seconds to wait for the reply (default: config, 2)")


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
        key_id = args.key_id or key_id_of(key_path)
        if not KEY_ID_RE.fullmatch(key_id):
            raise ConfigError([f"key id {key_id!r}: must be 1..32 of [A-Za-z0-9_-] (give --key-id or rename the file)"])
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return EXIT_NO_ANSWER
    timeout_s = args.timeout if args.timeout is not None else cfg.reply_timeout_s
    try:
        with GroundClient.from_config(cfg, vehicle) as client:
            reply = client.send(GroundCommandKind(args.cmd), key_bytes, timeout_s, key_id=key_id)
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
