"""``spero-onboard replay DIR``: feed a recorded flight through the same core and compare, tick by tick.

DIR is one run directory (it holds ``inputs-*.sprl``) or a log directory holding run directories (every
run is replayed, oldest first). Prints each run's state sequence and "reproduced exactly (N ticks)", or
where it diverged: tick, time, expected vs got. Exit 0 when every run reproduced, 1 when one diverged or
its log is unreadable (corrupt, with the byte offset; missing its start; a record whose payload is not
its kind's), 2 when DIR holds no raw input log. It never ends in a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from spero_onboard.errors import ConfigError
from spero_onboard.logs.rawlog import RawLogError
from spero_onboard.logs.replay import find_runs, load_run, replay_run

EXIT_OK = 0
EXIT_DIVERGED = 1
EXIT_NO_LOG = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", metavar="DIR", help="a run directory, or a log directory of runs")
    parser.add_argument("--quiet", action="store_true", help="print only each run's verdict")


def run(args: argparse.Namespace) -> int:
    root = Path(args.dir)
    if not root.is_dir():
        print(f"replay: {root}: not a directory", file=sys.stderr)
        return EXIT_NO_LOG
    runs = find_runs(root)
    if not runs:
        print(f"replay: {root}: no raw input log (inputs-*.sprl) here or in its run directories", file=sys.stderr)
        return EXIT_NO_LOG
    failed = 0
    for run_dir in runs:
        try:
            recorded = load_run(run_dir)
            report = replay_run(recorded)
        except (RawLogError, ConfigError, KeyError, ValueError, TypeError) as exc:  # the log: named, exit 1
            print(
                f"{run_dir.name}: cannot replay: {type(exc).__name__ + ': ' if isinstance(exc, KeyError) else ''}{exc}"
            )
            failed += 1
            continue
        except Exception as exc:  # never a traceback: say what broke, and that it is ours to fix
            print(f"{run_dir.name}: cannot replay: internal error {type(exc).__name__}: {exc} (a bug; keep this log)")
            failed += 1
            continue
        if not args.quiet:
            print(f"{run_dir.name}: {report.ticks} ticks, state sequence:")
            for index, t_ns, state in report.sequence:
                print(f"  tick {index:7d}  t = {(t_ns - report.start_ns) / 1e9:9.3f} s  {state}")
            for note in report.notes:
                print(f"  note: {note}")
        print(report.summary())
        failed += not report.ok
    return EXIT_DIVERGED if failed else EXIT_OK
