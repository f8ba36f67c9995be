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
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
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


#: Bounds of a user's YAML file (config, protocol, the bridge's config): lrsim's own files are
#: a few kB and a few hundred nodes. A bigger file, or one whose anchors and aliases expand to
#: more nodes (a "billion laughs" bomb of 300 bytes expands to 10^9), is refused before it is
#: built: reading stays well under a second whatever the file holds.
MAX_YAML_BYTES = 128 * 1024
MAX_YAML_NODES = 10_000

# YAML 1.1 floats need a dot ("1.0e+6"); people write 1e6, 2E-3 and so does every other tool.
_EXP_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")


class _BoundedLoader(yaml.SafeLoader):
    """The safe loader, counting every node as it would be expanded (an alias counts the whole
    subtree it stands for), so an alias bomb stops at ``MAX_YAML_NODES`` while it is composed;
    it also reads 1e6 as a float."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._size: dict[int, int] = {}
        self._keep: list = []

    def compose_node(self, parent, index):  # type: ignore[no-untyped-def]
        node = super().compose_node(parent, index)
        size = self._size.get(id(node))
        if size is None:  # a node composed just now (an alias returns one composed before)
            size = 1
            if isinstance(node, yaml.SequenceNode):
                size += sum(self._size.get(id(v), 1) for v in node.value)
            elif isinstance(node, yaml.MappingNode):
                size += sum(self._size.get(id(k), 1) + self._size.get(id(v), 1)
                            for k, v in node.value)
            self._size[id(node)] = size
            self._keep.append(node)  # ids stay unique while the nodes live
            if len(self._keep) > MAX_YAML_NODES:  # a long list: stop before it closes
                raise _TooBig(node.start_mark, len(self._keep))
        if size > MAX_YAML_NODES:  # the root's size is the whole document's
            raise _TooBig(node.start_mark, size)
        return node


_BoundedLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", _EXP_FLOAT, list("-+0123456789")
)


class _TooBig(Exception):
    def __init__(self, mark, n: int) -> None:
        super().__init__(n)
        self.mark = mark
        self.n = n


def _from_node(node: yaml.Node, file: str, loader: _BoundedLoader) -> _Loc:
    line = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[str, _Loc] = {}
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k)
            if key in out:
                raise ConfigError(f"{file}:{k.start_mark.line + 1}: duplicate key {key!r}")
            child = _from_node(v, file, loader)
            child.line = k.start_mark.line + 1
            out[key] = child
        return _Loc(out, file, line)
    if isinstance(node, yaml.SequenceNode):
        return _Loc([_from_node(v, file, loader) for v in node.value], file, line)
    try:
        value = loader.construct_object(node, deep=True)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{file}:{line}: malformed YAML: {getattr(exc, 'problem', exc)}"
                          ) from None
    return _Loc(value, file, line)


def _locate(value: Any, file: str) -> _Loc:
    if isinstance(value, dict):
        return _Loc({str(k): _locate(v, file) for k, v in value.items()}, file, None)
    if isinstance(value, (list, tuple)):
        return _Loc([_locate(v, file) for v in value], file, None)
    return _Loc(value, file, None)


def _parse_yaml(text: str, file: str) -> _Loc:
    """The one YAML reader of lrsim's input files: bounded in size and in expanded nodes,
    every value with its file and line; any problem is a one-line ConfigError."""
    if len(text) > MAX_YAML_BYTES:
        raise ConfigError(f"{file}: {len(text)} characters is too big for a YAML file of "
                          f"lrsim (at most {MAX_YAML_BYTES})")
    loader = _BoundedLoader(text)
    try:
        node = loader.get_single_node()
    except _TooBig as exc:
        raise ConfigError(
            f"{file}:{exc.mark.line + 1}: more than {MAX_YAML_NODES} values once its anchors "
            "and aliases are expanded: refused (an alias bomb, or far too big for a config)"
        ) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{file}:{mark.line + 1}" if mark is not None else file
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{where}: malformed YAML: {problem}") from None
    except RecursionError:
        raise ConfigError(f"{file}: YAML nested too deeply") from None
    finally:
        loader.dispose()
    if node is None:
        return _Loc({}, file, 1)
    try:
        loc = _from_node(node, file, loader)
    except RecursionError:
        raise ConfigError(f"{file}: YAML nested too deeply (or an alias refers to itself)"
                          ) from None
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


#: Bounds every value has when its field states none: no number of lrsim's config comes near
#: them, and a number beyond them is a typo or an attack (10^20 runs, a gain of 1e300).
MAX_MAGNITUDE = 1e9
#: The longest list a config key takes (harmonics, onsets, conditions).
MAX_LIST = 1000


def _plain(val: Any) -> Any:
    """A located value without its locations (for messages)."""
    if isinstance(val, _Loc):
        return _plain(val.value)
    if isinstance(val, dict):
        return {k: _plain(v) for k, v in val.items()}
    if isinstance(val, list):
        return [_plain(v) for v in val]
    return val


def _show(val: Any, width: int = 60) -> str:
    """``repr`` of a value for a one-line message: plain, and cut to ``width`` characters."""
    text = repr(_plain(val))
    return text if len(text) <= width else text[: width - 3] + "..."


def _number_hint(val: Any) -> str:
    """What to say about text where a number belongs: quoted numbers are a common slip."""
    if isinstance(val, str):
        try:
            float(val.replace("_", ""))
        except ValueError:
            return ""
        return " (write the number without quotes)"
    return ""


def _convert(tp: Any, loc: _Loc, key: str, meta: dict) -> Any:
    origin = typing.get_origin(tp)
    val = loc.value
    bad = f"{_where(loc)}: {key}:"
    if dataclasses.is_dataclass(tp):
        return _build(tp, loc, key)
    if origin is tuple:
        (item_tp, _) = typing.get_args(tp)
        if not isinstance(val, list):
            raise ConfigError(f"{bad} expected a list, got {_show(val)}")
        if len(val) > MAX_LIST:
            raise ConfigError(f"{bad} {len(val)} items is too many (at most {MAX_LIST})")
        return tuple(_convert(item_tp, v, f"{key}[{i}]", meta) for i, v in enumerate(val))
    if origin is dict:
        _, val_tp = typing.get_args(tp)
        if not isinstance(val, dict):
            raise ConfigError(f"{bad} expected a mapping, got {_show(val)}")
        if len(val) > MAX_LIST:
            raise ConfigError(f"{bad} {len(val)} entries is too many (at most {MAX_LIST})")
        return {k: _convert(val_tp, v, f"{key}.{k}", meta) for k, v in val.items()}
    if tp is bool:
        if not isinstance(val, bool):
            raise ConfigError(f"{bad} expected true or false, got {_show(val)}")
        return val
    if tp is int:
        if isinstance(val, bool) or not isinstance(val, int):
            raise ConfigError(f"{bad} expected a whole number, got {_show(val)}"
                              f"{_number_hint(val)}")
        out: Any = val
    elif tp is float:
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise ConfigError(f"{bad} expected a number, got {_show(val)}{_number_hint(val)}")
        try:
            out = float(val)
        except OverflowError:
            out = math.inf
        if not math.isfinite(out):
            raise ConfigError(f"{bad} expected a finite number, got {_show(val)}")
    elif tp is str:
        if not isinstance(val, str):
            raise ConfigError(f"{bad} expected text, got {_show(val)}")
        out = val
        choices = meta.get("choices")
        if callable(choices):  # a registry's names, read when the value is checked
            choices = choices()
        if choices and out not in choices:
            raise ConfigError(f"{bad} {_show(out)} is not one of {', '.join(choices)}")
        if len(out) > 4096:
            raise ConfigError(f"{bad} {len(out)} characters is too long (at most 4096)")
        return out
    else:  # pragma: no cover - a programming error in the schema
        raise TypeError(f"unsupported config type {_type_name(tp)} at {key}")
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None and (out < lo or (meta.get("lo_open") and out == lo)):
        op = ">" if meta.get("lo_open") else ">="
        raise ConfigError(f"{bad} {_show(val)} is out of range (must be {op} {lo})")
    if hi is not None and out > hi:
        raise ConfigError(f"{bad} {_show(val)} is out of range (must be <= {hi})")
    if (hi is None and out > MAX_MAGNITUDE) or (lo is None and out < -MAX_MAGNITUDE):
        raise ConfigError(f"{bad} {_show(val)} is out of range (at most {MAX_MAGNITUDE:g} in "
                          "size)")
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
    kept; a missing, unreadable, oversized or malformed file is a one-line ConfigError. At
    most ``MAX_YAML_BYTES`` + 1 bytes are read (``/dev/zero`` is refused, not read)."""
    p = Path(path)
    try:
        if p.is_dir():
            raise ConfigError(f"{p}: is a folder, not a {what} file")
        with open(p, "rb") as f:
            data = f.read(MAX_YAML_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such {what} file") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read {what} file: {exc.strerror or exc}") from None
    if len(data) > MAX_YAML_BYTES:
        raise ConfigError(f"{p}: more than {MAX_YAML_BYTES} bytes is too big for a {what} "
                          "file of lrsim")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: cannot read {what} file: not UTF-8 text (byte "
                          f"{exc.start})") from None
    return _parse_yaml(text, str(p))


def _at(tree: _Loc, dotted: str) -> _Loc | None:
    node: _Loc | None = tree
    for part in dotted.split("."):
        if node is None or not isinstance(node.value, dict):
            return None
        node = node.value.get(part)
    return node


def _blame(tree: _Loc, *keys: str) -> tuple[str, str]:
    """``(where, key)`` of the first of ``keys`` that the user wrote (not the packaged
    defaults): the rule that spans several keys is reported at the one they typed."""
    found = [(k, _at(tree, k)) for k in keys]
    for k, loc in found:
        if loc is not None and loc.file != DEFAULTS:
            return _where(loc), k
    k, loc = found[0]
    return (_where(loc) if loc is not None else _where(tree)), k


#: The file name of the packaged defaults in messages (``app.config.load_config``).
DEFAULTS = "<defaults>"


def check_run_config(cfg: Config, tree: _Loc) -> None:
    """The rules of a user's config that span sections, each reported at the key the user
    wrote with its file and line: a measurement window inside the run, onsets in order and
    within the run (those the user wrote), the pilot's delays whole ticks at the tick rate,
    and the model pilot's closed loop stable for every set of ``pilot.sets`` (gains that make
    it unstable only fly to 10^7 m, and identifying such a run means nothing)."""
    tm, tg = cfg.timing, cfg.target
    if tm.measurement_start_s >= tm.duration_s:
        w, k = _blame(tree, "timing.duration_s", "timing.measurement_start_s")
        raise ConfigError(
            f"{w}: {k}: the run ({tm.duration_s:g} s) ends before its measurement window "
            f"starts (timing.measurement_start_s {tm.measurement_start_s:g} s): no RMS(e_y) "
            "or max|e_y| could be measured")
    for i, onset in enumerate(tg.onsets_s):
        key = f"target.onsets_s[{i}]"
        onsets = _at(tree, "target.onsets_s")
        item = onsets.value[i] if onsets is not None and isinstance(onsets.value, list) \
            and i < len(onsets.value) else onsets
        w = _where(item) if item is not None else _where(tree)
        if i and onset <= tg.onsets_s[i - 1]:
            raise ConfigError(f"{w}: {key}: {onset:g} s is not after the onset before it "
                              f"({tg.onsets_s[i - 1]:g} s): onsets must rise")
        # an onset the user wrote past the run they wrote; the packaged onsets (10 and 35 s)
        # may lie past a short trial run (duration_s: 1), that run only has no reposition
        if not 0.0 <= onset < tm.duration_s and (onsets is None or onsets.file != DEFAULTS):
            raise ConfigError(f"{w}: {key}: {onset:g} s is not within the run (0 to "
                              f"timing.duration_s {tm.duration_s:g} s)")
    pc = cfg.pilot
    for tau_key in ("pilot.tau_e_y_s", "pilot.tau_e_phi_s"):
        tau = getattr(pc, tau_key.split(".")[1])
        n = tau * tm.rate_hz
        if abs(n - round(n)) > 1e-9:
            w, k = _blame(tree, tau_key, "timing.rate_hz")
            raise ConfigError(
                f"{w}: {k}: {tau_key} = {tau:g} s is {n:.4g} ticks at timing.rate_hz "
                f"{tm.rate_hz:g} Hz; the pilot's delays must be whole ticks (e.g. 100 or 200 Hz "
                "for the paper's 0.1 and 0.25 s)")
    from pilot_models.theory import unstable_pole

    seen: dict[float, complex | None] = {}
    for name, ff in pc.sets.items():
        if ff.K_t_phi not in seen:  # only the roll feedforward enters the loop
            seen[ff.K_t_phi] = unstable_pole(cfg, name)
        z = seen[ff.K_t_phi]
        if z is None:
            continue
        s_pole = complex(np.log(z)) * tm.rate_hz if z != 0 else complex("nan")
        keys = [f"pilot.{f}" for f in ("K_e_phi", "K_e_y", "T_e_y_s", "tau_e_phi_s",
                                         "tau_e_y_s", "omega_nms", "zeta_nms",
                                         "K_c_phi_inverse")]
        keys += [f"pilot.sets.{name}.K_t_phi", "helicopter.K_c_phi", "helicopter.K_c_y",
                 "timing.rate_hz"]
        w, k = _blame(tree, *keys)
        raise ConfigError(
            f"{w}: {k}: the model pilot's closed loop with set {name} is unstable: pole "
            f"s = {s_pole.real:.3g}{s_pole.imag:+.3g}j 1/s (|z| = {abs(z):.4g} > 1 at "
            f"{tm.rate_hz:g} Hz); e_y would grow without bound")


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
    "build_dataclass", "check_run_config", "dump_yaml", "from_dict", "locate", "merge_located",
    "parse_located", "read_located", "to_dict", "where",
]
