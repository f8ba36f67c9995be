"""``lrsim bench TARGET``: measured speed against a named alternative, in the same run. The
targets are the benches of the registry in ``app/commands/bench_harness.py``."""

from __future__ import annotations

import argparse
import functools


def register(sub: argparse._SubParsersAction) -> None:
    from app.commands import bench_harness as h

    p = sub.add_parser("bench", help="measure speed against a named alternative")
    tsub = p.add_subparsers(dest="target", metavar="TARGET")
    for name, spec in h.benches().items():
        tp = tsub.add_parser(name, help=spec.help, description=spec.help)
        h.add_arguments(tp, spec)
        tp.set_defaults(func=functools.partial(h.run, spec))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
