"""Config assembly: the packaged defaults (``app/default.yaml``), a user YAML on top, parsed
once into the frozen ``Config`` of ``sessions.config`` (whose sections each package owns).
The schema's names are re-exported here for the application's commands."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from sessions.config import (  # noqa: F401 - the schema, re-exported for the app
    AxisLimits,
    Bridge,
    BridgeMonitor,
    Config,
    ConfigError,
    Display,  # noqa: F401
    Disturbance,
    Envelope,
    FeedforwardSet,
    Helicopter,
    Input,
    Located,
    MonitorLimits,
    Motion,
    Pilot,
    Remnant,
    Stick,
    Target,
    Timing,
    build_dataclass,
    check_run_config,
    dump_yaml,
    from_dict,
    locate,
    merge_located,
    parse_located,
    read_located,
    to_dict,
    where,
)


def default_text() -> str:
    """The packaged default YAML, as shipped."""
    return resources.files("app").joinpath("default.yaml").read_text(encoding="utf-8")


def load_config(path: str | Path | None = None) -> Config:
    """The packaged defaults with ``path`` (a user YAML) on top, validated.

    Raises ConfigError with a one-line, user-facing message on any problem.
    """
    tree = parse_located(default_text(), "<defaults>")
    if path is not None:
        tree = merge_located(tree, read_located(path, "config"))
    cfg = build_dataclass(Config, tree, "")
    check_run_config(cfg, tree)
    return cfg
