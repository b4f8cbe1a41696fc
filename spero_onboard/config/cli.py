"""``spero-onboard check-config PATH``: every problem with its key; exit 0 valid, 2 invalid."""

from __future__ import annotations

import argparse
import sys

from spero_onboard.config import config_hash, load_config
from spero_onboard.errors import ConfigError

EXIT_OK = 0
EXIT_INVALID = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", help="the TOML config file to check")


def run(args: argparse.Namespace) -> int:
    try:
        config = load_config(args.path)
    except ConfigError as exc:
        print(f"{args.path}: {len(exc.problems)} problem(s):", file=sys.stderr)
        for problem in exc.problems:
            print(f"  - {problem}", file=sys.stderr)
        return EXIT_INVALID
    print(
        f"{args.path}: valid (vehicle {config.vehicle!r}, mocap {config.mocap.source} body {config.mocap.body!r}, "
        f"fc1 {config.fc1.url} id {config.fc1.system_id}, fc2 {config.fc2.url} id {config.fc2.system_id}, "
        f"ground {'on' if config.ground is not None else 'off'}, "
        f"clock {'lockstep ' + config.sim.lockstep if config.sim and config.sim.lockstep else 'system'}; "
        f"sha256 {config_hash(args.path)[:16]})"
    )
    return EXIT_OK
