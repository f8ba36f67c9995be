"""``lrsim calibrate TARGET``: one-off calibrations whose result goes into the config."""

from __future__ import annotations

import argparse

from app.commands.dispatch import register_targets

TARGETS = ("remnant", "stick")


def register(sub: argparse._SubParsersAction) -> None:
    register_targets(sub, "calibrate",
                     "calibrate a config value (the remnant's intensity, the stick's stops)",
                     "calibrate", TARGETS)
