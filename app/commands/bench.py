"""``lrsim bench TARGET``: measured speed against a named alternative, in the same run.

Every bench is registered once, here in :data:`REGISTRY`; its module defines ``BENCH``, a
:class:`app.commands.bench_harness.Bench`, and the TARGETs are built from the registry."""

from __future__ import annotations

import argparse
import functools

from app.commands import bench_harness as h

#: Every bench, once: ``lrsim bench TARGET`` -> the module whose ``BENCH`` it runs.
REGISTRY: dict[str, str] = {
    "core": "app.commands.bench_core",
    "loop": "app.commands.bench_loop",
    "record": "app.commands.bench_record",
    "motion": "app.commands.bench_motion",
    "identify": "app.commands.bench_identify",
    "render": "app.commands.bench_render",
    "lsl": "app.commands.bench_lsl",
    "study": "app.commands.bench_study",
    "fit": "app.commands.bench_fit",
    "lab": "app.commands.bench_lab",
}


def benches() -> dict[str, h.Bench]:
    """The registered benches this build has (a module left out of it is not listed)."""
    from app.commands.dispatch import optional_module

    mods = {name: optional_module(mod) for name, mod in REGISTRY.items()}
    return {name: m.BENCH for name, m in mods.items() if m is not None}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure speed against a named alternative")
    tsub = p.add_subparsers(dest="target", metavar="TARGET")
    for name, spec in benches().items():
        tp = tsub.add_parser(name, help=spec.help, description=spec.help)
        h.add_arguments(tp, spec)
        tp.set_defaults(func=functools.partial(h.run, spec))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
