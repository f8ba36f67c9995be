"""``lrsim``: the command line. Each subcommand lives in ``app/commands/<name>.py`` with a
``register(subparsers)`` that adds its parser; heavy imports happen inside the commands, so
``--help`` answers fast and a headless run never imports pygame."""

from __future__ import annotations

import argparse
import sys
import typing

from app.commands.dispatch import optional_module, refuse_empty_paths
from app.errors import USER_ERRORS

#: Subcommands in the order ``--help`` lists them.
COMMANDS = (
    "headless",
    "run",
    "devices",
    "preflight",
    "latency-test",
    "replay",
    "export",
    "summary",
    "identify",
    "fit",
    "analyze",
    "simulate-study",
    "reproduce",
    "calibrate",
    "bridge",
    "bench",
    "config",
)


class Parser(argparse.ArgumentParser):
    """argparse with a one-line usage error: ``lrsim X: error: ... (lrsim X --help)``
    instead of the 3-5 line usage block (the subcommands' parsers are of this class too)."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="lrsim",
        description="Helicopter lateral-reposition simulator for manual-control research.",
    )
    from app import __version__

    parser.add_argument("--version", action="version", version=f"lrsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        mod = optional_module(f"app.commands.{name.replace('-', '_')}")
        if mod is not None:
            mod.register(sub)
    refuse_empty_paths(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as exc:
        print(f"lrsim {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP in a run (app.loop)
        print(f"lrsim {args.command}: {getattr(exc, 'reason', 'interrupted')}",
              file=sys.stderr)
        return getattr(exc, "exit_status", 130)
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
