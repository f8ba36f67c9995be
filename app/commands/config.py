"""``lrsim config``: print the resolved configuration (defaults + --config file)."""

from __future__ import annotations

import argparse

from app.commands.common import add_config_arg, config_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print the resolved configuration as YAML")
    add_config_arg(p)
    p.add_argument("--defaults", action="store_true", help="print the packaged default file")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from app.config import default_text, dump_yaml

    if args.defaults:
        print(default_text(), end="")
        return 0
    print(dump_yaml(config_from_args(args)), end="")
    return 0
