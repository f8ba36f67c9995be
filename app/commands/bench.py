"""``lrsim bench TARGET``: measured speed against a named alternative, in the same run."""

from __future__ import annotations

import argparse

from app.commands.dispatch import register_targets

TARGETS = ("core", "loop", "record", "motion", "identify", "render")


def register(sub: argparse._SubParsersAction) -> None:
    register_targets(sub, "bench", "measure speed against a named alternative", "bench", TARGETS)
