"""``spero-onboard run --config PATH [--dry-run]``: 0 on clean shutdown (SIGTERM), 2 on invalid config."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import sys

from spero_onboard import __version__
from spero_onboard.config import config_hash
from spero_onboard.errors import ConfigError, LinkError, StabilityError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INVALID_CONFIG = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="the TOML config (see examples/onboard.toml)")
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="compute and log every actuator value but send none and never arm",
    )
    parser.add_argument("--log-level", default="INFO", help="Python logging level (default INFO)")


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.INFO),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    from spero_onboard.app.startup import startup_check

    check = startup_check(args.config)  # exactly what check-config runs (app/startup.py)
    if check.config is None:
        print(f"{args.config}: invalid configuration, {len(check.problems)} problem(s):", file=sys.stderr)
        for problem in check.problems:
            print(f"  - {problem}", file=sys.stderr)
        return EXIT_INVALID_CONFIG
    cfg = check.config
    digest = config_hash(args.config)
    logging.getLogger("spero_onboard.daemon").info(
        "spero-onboard %s, config %s sha256 %s%s",
        __version__,
        args.config,
        digest,
        " (DRY RUN)" if args.dry_run else "",
    )
    from spero_onboard.app import startup_phases
    from spero_onboard.app.daemon import Daemon
    from spero_onboard.logs.flight import attach_logs

    startup_phases.mark("imported")
    try:
        daemon = Daemon(cfg, config_hash=digest, dry_run=bool(args.dry_run))
    except (StabilityError, ConfigError) as exc:
        print(f"{args.config}: refused: {exc}", file=sys.stderr)
        return EXIT_INVALID_CONFIG
    try:
        logs = attach_logs(daemon, args.config)  # tlog, raw input log, events (spero_onboard/logs)
    except OSError as exc:
        logging.getLogger("spero_onboard.daemon").error("FLIGHT LOGS OFF: cannot open [daemon] log_dir: %s", exc)
        logs = None
    startup_phases.mark("configured")
    try:
        with contextlib.nullcontext() if logs is None else logs:
            return asyncio.run(daemon.run())
    except LinkError as exc:
        print(f"spero-onboard: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except Exception as exc:  # a bug (the daemon drove the actuators to their safe values first): exit 1
        while isinstance(exc, ExceptionGroup) and exc.exceptions:  # the TaskGroup's: name the error itself
            exc = exc.exceptions[0]
        print(f"spero-onboard: internal error, stopped after the safe values: {type(exc).__name__}: {exc}",
              file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
