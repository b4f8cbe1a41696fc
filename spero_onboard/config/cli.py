"""``spero-onboard check-config PATH``: every problem with its key; exit 0 valid, 2 invalid.

It runs ``app/startup.py``'s ``startup_check``, the same function ``spero-onboard run`` runs before it opens
any connection (the file's values, the gains' stability, the parameter and key files)."""

from __future__ import annotations

import argparse
import sys

from spero_onboard.config import config_hash

EXIT_OK = 0
EXIT_INVALID = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", help="the TOML config file to check")


def run(args: argparse.Namespace) -> int:
    from spero_onboard.app.startup import startup_check  # what `run` checks before it opens a connection

    check = startup_check(args.path)
    config = check.config
    if config is None:
        print(f"{args.path}: invalid configuration, {len(check.problems)} problem(s):", file=sys.stderr)
        for problem in check.problems:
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
