"""``lrsim calibrate TARGET``: one-off calibrations whose result goes into the config."""

from __future__ import annotations

import argparse

from app.commands.dispatch import register_targets

TARGETS = ("remnant",)


def register(sub: argparse._SubParsersAction) -> None:
    register_targets(sub, "calibrate", "calibrate a config value (the remnant's intensity)",
                     "calibrate", TARGETS)
