"""Pieces shared by the subcommands: the config option, overrides, JSON output."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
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


def json_safe(obj: Any) -> Any:
    """Plain JSON values: NaN and infinities become null (JSON has no word for them),
    numpy scalars become Python numbers."""
    if hasattr(obj, "item") and not isinstance(obj, (list, tuple, dict, str)):
        try:
            obj = obj.item()
        except (TypeError, ValueError):
            pass
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def print_json(obj: Any) -> None:
    """One JSON object on one line (the last line of stdout, for scripts)."""
    print(json.dumps(json_safe(obj), separators=(",", ":")))


def output_dir(path: str) -> Path:
    """The output folder of a command, created if needed (a clear error if it cannot be)."""
    from app.errors import UsageError

    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create output folder: {exc.strerror}") from None
    return out


def add_motion_arg(p: argparse.ArgumentParser, what: str = "stream motion cues") -> None:
    """``--motion [ENDPOINT]``: the same option on headless, run and replay."""
    p.add_argument(
        "--motion",
        nargs="?",
        const="",
        default=None,
        metavar="ENDPOINT",
        help=f"{what} to a bridge (default endpoint: motion.endpoint of the config, "
        "tcp://127.0.0.1:5556); see docs/MOTION.md",
    )


def motion_counts(timing: dict) -> dict:
    """What the motion publisher reported about a run (for the JSON summaries)."""
    return {k: timing.get(k) for k in ("motion_sent", "motion_dropped", "motion_connected")}
