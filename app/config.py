"""Configuration: the packaged YAML defaults, a user YAML on top, parsed once into frozen
dataclasses.

Every value keeps the file and line it came from until it is validated, so that a bad key or
value is reported as ``FILE:LINE: key: message`` (exit status 2 in the CLI, no traceback).
Sections are plain frozen dataclasses; ``metadata`` on a field gives its allowed range.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml


class ConfigError(Exception):
    """A configuration problem, already worded for the user (file, line, key, value)."""


def _rng(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False) -> dict:
    return {"min": lo, "max": hi, "lo_open": lo_open}


def _pos() -> dict:
    return _rng(0.0, None, lo_open=True)


@dataclass(frozen=True)
class Timing:
    rate_hz: float = field(default=100.0, metadata=_pos())
    duration_s: float = field(default=60.0, metadata=_pos())
    measurement_start_s: float = field(default=5.0, metadata=_rng(0.0))
    block_s: float = field(default=0.5, metadata=_rng(0.0, 1.0, lo_open=True))

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    def ticks(self, duration_s: float | None = None) -> int:
        """Number of ticks of a run of ``duration_s`` (default: the configured duration)."""
        d = self.duration_s if duration_s is None else duration_s
        return int(round(d * self.rate_hz))


@dataclass(frozen=True)
class Target:
    distance_m: float = field(default=121.92, metadata=_rng())
    reposition_s: float = field(default=15.0, metadata=_pos())
    onsets_s: tuple[float, ...] = (10.0, 35.0)
    directions: tuple[float, ...] = (1.0, -1.0)
    countdown_s: float = field(default=5.0, metadata=_rng(0.0))


@dataclass(frozen=True)
class Disturbance:
    gain: float = field(default=4.0, metadata=_rng(0.0))
    period_s: float = field(default=55.0, metadata=_pos())
    harmonics: tuple[int, ...] = (3, 5, 7, 11, 17, 23, 31, 41, 53, 71, 87)
    amplitudes: tuple[float, ...] = (0.7,) * 4 + (0.07,) * 7
    phases_rad: tuple[float, ...] = (
        3.0164, 3.6567, 1.6974, 4.8099, 4.9964, 1.1742, 3.0773, 2.7997, 4.0609, 4.4571, 4.7418
    )

    @property
    def unit_std_deg(self) -> float:
        """Standard deviation of the sum of sines at gain 1 (deg): sqrt(sum A^2 / 2)."""
        return math.sqrt(sum(a * a for a in self.amplitudes) / 2.0)


@dataclass(frozen=True)
class Helicopter:
    K_c_phi: float = field(default=1.2, metadata=_pos())
    K_c_y: float = field(default=9.81, metadata=_pos())


@dataclass(frozen=True)
class Stick:
    gain: float = field(default=3.0, metadata=_pos())
    max_deflection_deg: float = field(default=17.0, metadata=_rng(0.0, 90.0, lo_open=True))

    @property
    def max_deflection_rad(self) -> float:
        return math.radians(self.max_deflection_deg)


@dataclass(frozen=True)
class FeedforwardSet:
    K_t_y: float = field(default=0.0, metadata=_rng(0.0, 10.0))
    K_t_phi: float = field(default=0.0, metadata=_rng(0.0, 10.0))


_DEFAULT_SETS = {
    "FB": FeedforwardSet(0.0, 0.0),
    "RFF": FeedforwardSet(0.0, 1.0),
    "LFF": FeedforwardSet(1.0, 0.0),
    "RLFF": FeedforwardSet(1.0, 1.0),
}


@dataclass(frozen=True)
class Pilot:
    model: str = "RLFF"
    K_e_phi: float = field(default=2.5, metadata=_rng(0.0))
    tau_e_phi_s: float = field(default=0.25, metadata=_rng(0.0, 2.0))
    K_e_y: float = field(default=0.15, metadata=_rng(0.0))
    T_e_y_s: float = field(default=1.0, metadata=_rng(0.0))
    tau_e_y_s: float = field(default=0.1, metadata=_rng(0.0, 2.0))
    omega_nms: float = field(default=12.0, metadata=_pos())
    zeta_nms: float = field(default=0.2, metadata=_pos())
    K_c_phi_inverse: float = field(default=1.2, metadata=_pos())
    K_c_y_inverse: float = field(default=9.81, metadata=_pos())
    sets: dict[str, FeedforwardSet] = field(default_factory=lambda: dict(_DEFAULT_SETS))

    @property
    def feedforward(self) -> FeedforwardSet:
        return self.sets[self.model]


@dataclass(frozen=True)
class Remnant:
    enabled: bool = True
    K_n: float = field(default=0.2, metadata=_rng(0.0))
    omega_n: float = field(default=12.7, metadata=_pos())
    zeta_n: float = field(default=0.26, metadata=_pos())
    # spectral density of the white noise w (rad^2 s, two-sided): variance per tick is
    # intensity / dt, whatever the tick rate (SPEC §7, pilot_models/remnant.py)
    intensity: float = field(default=0.02464, metadata=_rng(0.0))


@dataclass(frozen=True)
class Input:
    joystick: int = field(default=0, metadata=_rng(0))
    axis: int = field(default=0, metadata=_rng(0))
    invert: bool = False
    dead_zone: float = field(default=0.0, metadata=_rng(0.0, 0.5))
    keyboard_rate_per_s: float = field(default=2.0, metadata=_pos())


@dataclass(frozen=True)
class Display:
    scene: str = field(default="outside", metadata={"choices": ("outside", "schematic")})
    width: int = field(default=1280, metadata=_rng(160, 16384))
    height: int = field(default=720, metadata=_rng(120, 16384))
    fullscreen: bool = False
    display_index: int = field(default=0, metadata=_rng(0))
    eye_height_ft: float = field(default=35.0, metadata=_pos())
    field_of_view_deg: float = field(default=60.0, metadata=_rng(10.0, 170.0))
    camera_pitch_deg: float = field(default=8.0, metadata=_rng(-45.0, 45.0))
    score_seconds: float = field(default=3.0, metadata=_rng(0.0))
    draw_every: int = field(default=0, metadata=_rng(0, 2))


@dataclass(frozen=True)
class Motion:
    """The simulator's side of the motion stream (SPEC §10, docs/MOTION.md)."""

    roll_gain: float = field(default=0.5, metadata=_rng())
    lateral_gain: float = field(default=0.06, metadata=_rng())
    lateral_center_m: float = field(default=60.96, metadata=_rng())
    endpoint: str = "tcp://127.0.0.1:5556"  # the bridge's SUB socket (the publisher connects)
    send_hwm: int = field(default=4, metadata=_rng(1, 1000))
    connect_wait_s: float = field(default=1.0, metadata=_rng(0.0, 60.0))
    curve_secret_key: str = ""  # this simulator's key pair file (*.key_secret); "" = no CURVE
    curve_server_key: str = ""  # the bridge's public key file (server.key)


@dataclass(frozen=True)
class AxisLimits:
    """One platform axis: |position| (rad or m), |velocity| (/s), |acceleration| (/s^2),
    |jerk| (/s^3: how fast the acceleration, the force the person feels, may change)."""

    position: float = field(default=1.0, metadata=_pos())
    velocity: float = field(default=1.0, metadata=_pos())
    acceleration: float = field(default=1.0, metadata=_pos())
    jerk: float = field(default=1.0, metadata=_pos())


@dataclass(frozen=True)
class MonitorLimits:
    """The outer monitor of one axis (wider than AxisLimits): tripping it latches FAULT."""

    position: float = field(default=1.0, metadata=_pos())
    velocity: float = field(default=1.0, metadata=_pos())
    acceleration: float = field(default=1.0, metadata=_pos())
    following_error: float = field(default=1.0, metadata=_pos())
    jerk: float = field(default=1.0, metadata=_pos())


@dataclass(frozen=True)
class BridgeMonitor:
    roll: MonitorLimits = field(
        default_factory=lambda: MonitorLimits(0.7, 1.3, 6.0, 0.15, 60.0)
    )
    lateral: MonitorLimits = field(
        default_factory=lambda: MonitorLimits(4.65, 1.8, 2.5, 0.3, 15.0)
    )


@dataclass(frozen=True)
class Envelope:
    """Plausible message values: anything outside is junk and rejected (not clamped)."""

    roll: float = field(default=1.0, metadata=_pos())
    lateral: float = field(default=10.0, metadata=_pos())
    roll_rate: float = field(default=10.0, metadata=_pos())
    lateral_vel: float = field(default=20.0, metadata=_pos())
    lateral_acc: float = field(default=50.0, metadata=_pos())


@dataclass(frozen=True)
class Bridge:
    """``lrsim bridge``: the safety process between the stream and the platform."""

    endpoint: str = "tcp://127.0.0.1:5556"  # SUB socket the bridge binds
    control: str = "tcp://127.0.0.1:5557"  # REP control socket (loopback only)
    rate_hz: float = field(default=200.0, metadata=_rng(10.0, 2000.0))
    engage_messages: int = field(default=10, metadata=_rng(1, 100000))
    stale_ms: float = field(default=100.0, metadata=_rng(1.0, 10000.0))
    max_age_ms: float = field(default=50.0, metadata=_rng(0.0, 10000.0))  # 0: no age check
    max_message_bytes: int = field(default=512, metadata=_rng(64, 65536))
    max_seq_gap: int = field(default=1000, metadata=_rng(1, 2**32))
    invalid_limit: int = field(default=10, metadata=_rng(1, 100000))
    invalid_window_s: float = field(default=1.0, metadata=_pos())
    max_messages_per_tick: int = field(default=200, metadata=_rng(1, 100000))
    engage_velocity_fraction: float = field(default=0.5, metadata=_rng(0.0, 1.0, lo_open=True))
    extrapolate_ms: float = field(default=20.0, metadata=_rng(0.0, 1000.0))
    engaged_position_tol: float = field(default=0.002, metadata=_pos())
    engaged_velocity_tol: float = field(default=0.02, metadata=_pos())
    parked_position_tol: float = field(default=0.0005, metadata=_pos())
    parked_velocity_tol: float = field(default=0.005, metadata=_pos())
    platform: str = field(default="sim", metadata={"choices": ("sim", "udp", "null")})
    udp_host: str = "127.0.0.1"
    udp_port: int = field(default=5560, metadata=_rng(1, 65535))
    sim_omega: float = field(default=40.0, metadata=_pos())  # servo natural frequency, rad/s
    sim_zeta: float = field(default=0.9, metadata=_pos())
    roll: AxisLimits = field(default_factory=lambda: AxisLimits(0.6, 1.0, 4.0, 40.0))
    lateral: AxisLimits = field(default_factory=lambda: AxisLimits(4.5, 1.5, 2.0, 10.0))
    monitor: BridgeMonitor = field(default_factory=BridgeMonitor)
    envelope: Envelope = field(default_factory=Envelope)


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
    """Cross-field rules that a single field's range cannot say."""
    where = _where(loc)
    if isinstance(obj, Target) and len(obj.onsets_s) != len(obj.directions):
        raise ConfigError(f"{where}: {prefix}: onsets_s and directions must have equal length")
    if isinstance(obj, Disturbance):
        n = {len(obj.harmonics), len(obj.amplitudes), len(obj.phases_rad)}
        if len(n) != 1:
            raise ConfigError(
                f"{where}: {prefix}: harmonics, amplitudes and phases_rad must have equal length"
            )
    if isinstance(obj, Bridge):
        for axis in ("roll", "lateral"):
            lim, mon = getattr(obj, axis), getattr(obj.monitor, axis)
            for q in ("position", "velocity", "acceleration", "jerk"):
                if getattr(mon, q) <= getattr(lim, q):
                    raise ConfigError(
                        f"{where}: {prefix}.monitor.{axis}.{q}: {getattr(mon, q)!r} must be "
                        f"wider than the limit {prefix}.{axis}.{q} = {getattr(lim, q)!r}"
                    )
            # the limiter's braking argument needs full acceleration reachable (a / j s) before
            # the slowest speed cap, the engage speed (docs/MOTION.md, Limits)
            need = lim.acceleration**2 / (obj.engage_velocity_fraction * lim.velocity)
            if lim.jerk < need:
                raise ConfigError(
                    f"{where}: {prefix}.{axis}.jerk: {lim.jerk!r} is too small for the "
                    f"acceleration: needs >= acceleration^2 / (engage_velocity_fraction * "
                    f"velocity) = {need:.4g}"
                )
    if isinstance(obj, Pilot) and obj.model not in obj.sets:
        raise ConfigError(
            f"{where}: {prefix}.model: {obj.model!r} is not one of {', '.join(obj.sets)}"
        )


def default_text() -> str:
    """The packaged default YAML, as shipped."""
    return resources.files("app").joinpath("default.yaml").read_text(encoding="utf-8")


def load_config(path: str | Path | None = None) -> Config:
    """The packaged defaults with ``path`` (a user YAML) on top, validated.

    Raises ConfigError with a one-line, user-facing message on any problem.
    """
    tree = _parse_yaml(default_text(), "<defaults>")
    if path is not None:
        tree = _merge(tree, read_located(path, "config"))
    return _build(Config, tree, "")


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


__all__ = [
    "Located",
    "parse_located",
    "read_located",
    "build_dataclass",
    "locate",
    "where",
    "Config",
    "ConfigError",
    "load_config",
    "from_dict",
    "to_dict",
    "dump_yaml",
    "default_text",
]
