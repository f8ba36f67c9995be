"""``lrsim reproduce FIG``: the paper's simulation figures, from our models."""

from __future__ import annotations

import argparse

from app.commands.dispatch import register_targets

TARGETS = ("fig1", "fig6", "fig8", "fig9", "fig12", "all")


def register(sub: argparse._SubParsersAction) -> None:
    register_targets(
        sub, "reproduce", "reproduce a figure of the paper's simulations", "reproduce", TARGETS
    )
