"""Commands with targets (``lrsim bench core``, ``lrsim reproduce fig6``): each target is a
module ``app/commands/<prefix>_<target>.py`` with ``add_arguments(parser)`` (optional), a
one-line ``HELP`` and ``main(args) -> int``; a missing module is not listed."""

from __future__ import annotations

import argparse
import importlib
from types import ModuleType


def optional_module(name: str) -> ModuleType | None:
    """The command module ``name``, or None when this build does not have it (an import
    error inside a module that exists is still raised)."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name != name:
            raise
        return None


def register_targets(
    sub: argparse._SubParsersAction, name: str, help_text: str, prefix: str, targets: tuple
) -> None:
    p = sub.add_parser(name, help=help_text)
    tsub = p.add_subparsers(dest="target", metavar="TARGET")
    for target in targets:
        mod = optional_module(f"app.commands.{prefix}_{target}")
        if mod is None:
            continue
        tp = tsub.add_parser(target, help=getattr(mod, "HELP", None))
        add = getattr(mod, "add_arguments", None)
        if add is not None:
            add(tp)
        tp.set_defaults(func=mod.main)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


#: The metavars of the options and arguments that name a file or folder.
PATH_METAVARS = frozenset({"FILE", "PATH", "DIR", "PNG", "OUT", "DATA", "P.yaml"})


def _nonempty(inner):
    def path(text: str):
        if text == "":
            raise argparse.ArgumentTypeError("an empty path")
        return inner(text) if inner is not None else text

    return path


def refuse_empty_paths(parser: argparse.ArgumentParser) -> None:
    """Every path option and argument of ``parser`` and its subcommands refuses "" (exit 2):
    ``--record ""`` meant no file at all, not the current folder."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                refuse_empty_paths(sub)
        elif action.metavar in PATH_METAVARS:
            action.type = _nonempty(action.type)
