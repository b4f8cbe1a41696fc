"""The one entry point, ``spero-onboard`` (SPEC section 9).

Each subcommand lives in the module that owns it; that module provides
``add_arguments(parser: argparse.ArgumentParser) -> None`` and ``run(args: argparse.Namespace) -> int``.
The table below is the whole command line; a module that is missing (or lacks ``run``) makes its
subcommand say "not implemented yet" instead of breaking the others. ``main`` imports only the module of
the command it runs (``spero-onboard run`` never imports the sim, the analysis or the replay); the full
parser, every module imported, is built for ``--help`` and anything that names no command.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType

from spero_onboard import IMPORTED_S, __version__

EXIT_NOT_IMPLEMENTED = 3


@dataclass(frozen=True)
class _Cmd:
    path: tuple[str, ...]  # ("gains", "check")
    module: str
    help: str


COMMANDS: tuple[_Cmd, ...] = (
    _Cmd(("run",), "spero_onboard.app.cli", "run the daemon (what systemd starts)"),
    _Cmd(("sim",), "sim.cli", "fly a scenario: the daemon, unchanged, against the SIL plant"),
    _Cmd(("check-config",), "spero_onboard.config.cli", "validate a config, every problem with its key"),
    _Cmd(("gains", "check"), "spero_onboard.analysis.cli_check", "continuous and sampled stability of every loop"),
    _Cmd(("gains", "tune"), "spero_onboard.analysis.cli_tune", "the paper's IAE + lambda*int(u^2) gain optimisation"),
    _Cmd(("replay",), "spero_onboard.logs.cli_replay", "feed a recorded flight through the same core"),
    _Cmd(("plot",), "sim.plots", "plots of a recorded or simulated flight"),
    _Cmd(("mocap", "probe"), "spero_onboard.mocap.cli_probe", "live transformed pose, rate and rejection counters"),
    _Cmd(("px4", "check"), "spero_onboard.px4.cli_check", "preflight parameter and origin checks against the boards"),
    _Cmd(("actuators", "test"), "spero_onboard.app.cli_actuators", "props-off bench test of one actuator set"),
    _Cmd(("ground", "watch"), "spero_onboard.ground.cli", "operator's live view over zenoh"),
    _Cmd(("ground", "send"), "spero_onboard.ground.cli_send", "send arm, disarm, kill, vtol, forward-flight"),
)


def _load(module_name: str) -> ModuleType | None:
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        # Only "this subcommand's module is not written yet" is tolerated; a missing dependency
        # inside an existing module is a real error and must surface.
        if exc.name is not None and module_name.startswith(exc.name):
            return None
        raise


def _not_implemented(name: str) -> Callable[[argparse.Namespace], int]:
    def handler(_args: argparse.Namespace) -> int:
        print(f"spero-onboard {name}: not implemented yet", file=sys.stderr)
        return EXIT_NOT_IMPLEMENTED

    return handler


def build_parser(only: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The command line; with ``only`` (a command's words, e.g. ``("run",)``) only that command's module is
    imported and the others are listed without their options."""
    parser = argparse.ArgumentParser(
        prog="spero-onboard",
        description="Flight software of SPERO's companion computer, and its software-in-the-loop sim.",
    )
    parser.add_argument("--version", action="version", version=f"spero-onboard {__version__}")
    top = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    groups: dict[str, argparse._SubParsersAction[argparse.ArgumentParser]] = {}
    for cmd in COMMANDS:
        skipped = only is not None and tuple(only) != cmd.path
        module = None if skipped else _load(cmd.module)
        implemented = skipped or (module is not None and hasattr(module, "run"))
        help_text = cmd.help if implemented else f"{cmd.help} (not implemented yet)"
        if len(cmd.path) == 1:
            sub = top.add_parser(cmd.path[0], help=help_text, description=help_text)
        else:
            group_name, leaf = cmd.path
            if group_name not in groups:
                group_parser = top.add_parser(group_name, help=f"{group_name} commands")
                groups[group_name] = group_parser.add_subparsers(
                    dest=f"{group_name}_command", metavar="SUBCOMMAND", required=True
                )
            sub = groups[group_name].add_parser(leaf, help=help_text, description=help_text)
        if skipped:
            continue
        if implemented:
            assert module is not None
            if hasattr(module, "add_arguments"):
                module.add_arguments(sub)
            sub.set_defaults(handler=module.run)
        else:
            sub.set_defaults(handler=_not_implemented(" ".join(cmd.path)))
    return parser


def _command_of(argv: Sequence[str]) -> tuple[str, ...] | None:
    """The command ``argv`` starts with (its words), or None."""
    for cmd in COMMANDS:
        if tuple(argv[: len(cmd.path)]) == cmd.path:
            return cmd.path
    return None


def main(argv: Sequence[str] | None = None) -> int:
    from spero_onboard.app import startup_phases

    startup_phases.STAMPS.setdefault("main", IMPORTED_S)
    words = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(_command_of(words)).parse_args(words)
    handler: Callable[[argparse.Namespace], int] = args.handler
    return int(handler(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
