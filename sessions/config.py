"""The whole configuration of a run, composed of the sections each package owns, and the
YAML machinery that builds it with file and line.

The run file's header holds this tree, so the package that reads run files composes it:
``plant`` (timing, target, disturbance, helicopter, stick), ``pilot_models`` (pilot,
remnant), ``io_devices`` (input, motion, bridge) and ``scenes`` (display). Every value keeps
the file and line it came from until it is validated, so that a bad key or value is reported
as ``FILE:LINE: key: message`` (exit status 2 in the CLI, no traceback). The packaged
defaults and a user's file are merged by ``app.config.load_config``.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from io_devices.config import (
    AxisLimits,
    Bridge,
    BridgeMonitor,
    Envelope,
    Input,
    MonitorLimits,
    Motion,
)
from pilot_models.config import DEFAULT_SETS, FeedforwardSet, Pilot, Remnant
from plant.config import Disturbance, Helicopter, Stick, Target, Timing
from plant.errors import ConfigError
from scenes.config import Display
from sessions.quality import Quality


@dataclass(frozen=True)
class Config:
    """The whole resolved configuration of one run (it goes into every run file's header)."""

    timing: Timing = field(default_factory=Timing)
    target: Target = field(default_factory=Target)
    disturbance: Disturbance = field(default_factory=Disturbance)
    helicopter: Helicopter = field(default_factory=Helicopter)
    stick: Stick = field(default_factory=Stick)
    pilot: Pilot = field(default_factory=Pilot)
    remnant: Remnant = field(default_factory=Remnant)
    input: Input = field(default_factory=Input)
    display: Display = field(default_factory=Display)
    motion: Motion = field(default_factory=Motion)
    bridge: Bridge = field(default_factory=Bridge)
    quality: Quality = field(default_factory=Quality)

    def replace(self, **changes: Any) -> Config:
        """A copy with dotted keys changed, e.g. ``replace(**{"pilot.model": "FB"})``;
        values are validated like YAML values."""
        tree = to_dict(self)
        for dotted, value in changes.items():
            node = tree
            parts = dotted.split(".")
            for p in parts[:-1]:
                if not isinstance(node, dict) or p not in node:
                    raise ConfigError(f"override {dotted}: unknown key {p!r}")
                node = node[p]
            if parts[-1] not in node:
                raise ConfigError(f"override {dotted}: unknown key {parts[-1]!r}")
            node[parts[-1]] = value
        return _build(Config, _locate(tree, "<override>"), "")


# ----------------------------------------------------------------------------- loading


@dataclass
class _Loc:
    """A YAML value with the place it came from."""

    value: Any
    file: str
    line: int | None


def _from_node(node: yaml.Node, file: str) -> _Loc:
    line = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[str, _Loc] = {}
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k)
            if key in out:
                raise ConfigError(f"{file}:{k.start_mark.line + 1}: duplicate key {key!r}")
            child = _from_node(v, file)
            child.line = k.start_mark.line + 1
            out[key] = child
        return _Loc(out, file, line)
    if isinstance(node, yaml.SequenceNode):
        return _Loc([_from_node(v, file) for v in node.value], file, line)
    return _Loc(yaml.safe_load(yaml.serialize(node)), file, line)


def _locate(value: Any, file: str) -> _Loc:
    if isinstance(value, dict):
        return _Loc({str(k): _locate(v, file) for k, v in value.items()}, file, None)
    if isinstance(value, (list, tuple)):
        return _Loc([_locate(v, file) for v in value], file, None)
    return _Loc(value, file, None)


def _parse_yaml(text: str, file: str) -> _Loc:
    try:
        node = yaml.compose(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{file}:{mark.line + 1}" if mark is not None else file
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{where}: malformed YAML: {problem}") from None
    if node is None:
        return _Loc({}, file, 1)
    loc = _from_node(node, file)
    if not isinstance(loc.value, dict):
        raise ConfigError(f"{file}:{loc.line}: the top level must be a mapping of sections")
    return loc


def _merge(base: _Loc, over: _Loc) -> _Loc:
    if isinstance(base.value, dict) and isinstance(over.value, dict):
        merged = dict(base.value)
        for k, v in over.value.items():
            merged[k] = _merge(base.value[k], v) if k in base.value else v
        return _Loc(merged, over.file, over.line)
    return over


def _where(loc: _Loc) -> str:
    return f"{loc.file}:{loc.line}" if loc.line else loc.file


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(tp: Any, loc: _Loc, key: str, meta: dict) -> Any:
    origin = typing.get_origin(tp)
    val = loc.value
    bad = f"{_where(loc)}: {key}:"
    if dataclasses.is_dataclass(tp):
        return _build(tp, loc, key)
    if origin is tuple:
        (item_tp, _) = typing.get_args(tp)
        if not isinstance(val, list):
            raise ConfigError(f"{bad} expected a list, got {val!r}")
        return tuple(_convert(item_tp, v, f"{key}[{i}]", meta) for i, v in enumerate(val))
    if origin is dict:
        _, val_tp = typing.get_args(tp)
        if not isinstance(val, dict):
            raise ConfigError(f"{bad} expected a mapping, got {val!r}")
        return {k: _convert(val_tp, v, f"{key}.{k}", meta) for k, v in val.items()}
    if tp is bool:
        if not isinstance(val, bool):
            raise ConfigError(f"{bad} expected true or false, got {val!r}")
        return val
    if tp is int:
        if isinstance(val, bool) or not isinstance(val, int):
            raise ConfigError(f"{bad} expected a whole number, got {val!r}")
        out: Any = val
    elif tp is float:
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise ConfigError(f"{bad} expected a number, got {val!r}")
        out = float(val)
        if not math.isfinite(out):
            raise ConfigError(f"{bad} expected a finite number, got {val!r}")
    elif tp is str:
        if not isinstance(val, str):
            raise ConfigError(f"{bad} expected text, got {val!r}")
        out = val
        choices = meta.get("choices")
        if callable(choices):  # a registry's names, read when the value is checked
            choices = choices()
        if choices and out not in choices:
            raise ConfigError(f"{bad} {out!r} is not one of {', '.join(choices)}")
        return out
    else:  # pragma: no cover - a programming error in the schema
        raise TypeError(f"unsupported config type {_type_name(tp)} at {key}")
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None and (out < lo or (meta.get("lo_open") and out == lo)):
        op = ">" if meta.get("lo_open") else ">="
        raise ConfigError(f"{bad} {val!r} is out of range (must be {op} {lo})")
    if hi is not None and out > hi:
        raise ConfigError(f"{bad} {val!r} is out of range (must be <= {hi})")
    return out


def _build(cls: type, loc: _Loc, prefix: str) -> Any:
    if not isinstance(loc.value, dict):
        raise ConfigError(f"{_where(loc)}: {prefix or 'config'}: expected a mapping")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, child in loc.value.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if key not in fields:
            known = ", ".join(fields)
            raise ConfigError(f"{_where(child)}: unknown key {dotted!r} (known here: {known})")
        kwargs[key] = _convert(hints[key], child, dotted, dict(fields[key].metadata))
    try:
        obj = cls(**kwargs)
    except TypeError as exc:  # pragma: no cover - missing required fields
        raise ConfigError(f"{_where(loc)}: {prefix}: {exc}") from None
    _check_consistency(obj, loc, prefix)
    return obj


def _check_consistency(obj: Any, loc: _Loc, prefix: str) -> None:
    """Cross-field rules that a single field's range cannot say: each section's own
    ``check(prefix)`` (it raises ``ValueError`` naming the key), reported with file and line."""
    check = getattr(obj, "check", None)
    if check is None:
        return
    try:
        check(prefix)
    except ValueError as exc:
        raise ConfigError(f"{_where(loc)}: {exc}") from None


def read_located(path: str | Path, what: str) -> _Loc:
    """A user's YAML file (a ``what``: config, protocol, ...) parsed with file and line
    kept; a missing, unreadable or malformed file is a one-line ConfigError."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such {what} file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read {what} file: {exc}") from None
    return _parse_yaml(text, str(p))


def to_dict(obj: Any) -> Any:
    """Plain dicts/lists/scalars of a config (for YAML, JSON and msgpack)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def from_dict(tree: dict, file: str = "<run header>") -> Config:
    """Rebuild a Config from ``to_dict`` output (e.g. a run file's header), validated."""
    return _build(Config, _locate(tree, file), "")


def dump_yaml(cfg: Config) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False, default_flow_style=None)


# The same machinery for other YAML files of the project (protocols, session sidecars): values
# that keep their file and line, and frozen dataclasses built from them with the same checks.
Located = _Loc
parse_located = _parse_yaml
build_dataclass = _build
locate = _locate
where = _where
merge_located = _merge

__all__ = [
    "AxisLimits", "Bridge", "BridgeMonitor", "Config", "ConfigError", "DEFAULT_SETS",
    "Display", "Disturbance", "Envelope", "FeedforwardSet", "Helicopter", "Input",
    "Located", "MonitorLimits", "Motion", "Pilot", "Quality", "Remnant", "Stick", "Target",
    "Timing",
    "build_dataclass", "dump_yaml", "from_dict", "locate", "merge_located", "parse_located",
    "read_located", "to_dict", "where",
]
