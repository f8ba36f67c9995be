"""Pieces shared by the subcommands: the config option, overrides, JSON output."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from app.config import Config, load_config


def add_config_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config", metavar="FILE", help="YAML file overriding any part of the defaults"
    )


def config_from_args(args: argparse.Namespace, **overrides: Any) -> Config:
    """The packaged defaults, the user's --config file, then command-line overrides
    (dotted keys; None values are skipped)."""
    cfg = load_config(getattr(args, "config", None))
    changes = {k: v for k, v in overrides.items() if v is not None}
    return cfg.replace(**changes) if changes else cfg


def _clean(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def print_json(obj: Any) -> None:
    """One JSON object on one line (the last line of stdout, for scripts)."""
    print(json.dumps(_clean(obj), separators=(",", ":")))
