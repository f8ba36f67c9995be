"""The devices' sections of the configuration: ``input`` (joystick, keyboard, mouse),
``motion`` (the simulator's side of the motion stream) and ``bridge`` (the motion-platform
bridge and its limits)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from plant.config import PlantConfig, pos, rng


def _platform_names() -> tuple[str, ...]:
    from io_devices.platforms import PLATFORMS

    return PLATFORMS.names()


@dataclass(frozen=True)
class Input:
    joystick: int = field(default=0, metadata=rng(0))
    axis: int = field(default=0, metadata=rng(0))
    invert: bool = False
    dead_zone: float = field(default=0.0, metadata=rng(0.0, 0.5))
    keyboard_rate_per_s: float = field(default=2.0, metadata=pos())
    # the joystick axis's calibration (readings in [-1, 1]): its stops and its rest; a lab
    # session measures them at its start (docs/FORMAT.md, session.yaml) and its runs carry them
    axis_min: float = field(default=-1.0, metadata=rng(-1.0, 1.0))
    axis_centre: float = field(default=0.0, metadata=rng(-1.0, 1.0))
    axis_max: float = field(default=1.0, metadata=rng(-1.0, 1.0))

    def check(self, prefix: str) -> None:
        lo, c, hi = self.axis_min, self.axis_centre, self.axis_max
        if not (lo + MIN_HALF_TRAVEL <= c <= hi - MIN_HALF_TRAVEL):
            raise ValueError(
                f"{prefix}.axis_min/axis_centre/axis_max: {lo!r} / {c!r} / {hi!r}: each stop "
                f"must be at least {MIN_HALF_TRAVEL:g} from the centre"
            )


#: A calibrated stop closer than this to the centre (in axis units) is a stick that was not
#: moved to its stops: refused.
MIN_HALF_TRAVEL = 0.5


@dataclass(frozen=True)
class Motion:
    """The simulator's side of the motion stream (SPEC §10, docs/MOTION.md)."""

    roll_gain: float = field(default=0.5, metadata=rng())
    lateral_gain: float = field(default=0.06, metadata=rng())
    lateral_center_m: float = field(default=60.96, metadata=rng())
    endpoint: str = "tcp://127.0.0.1:5556"  # the bridge's SUB socket (the publisher connects)
    send_hwm: int = field(default=4, metadata=rng(1, 1000))
    connect_wait_s: float = field(default=1.0, metadata=rng(0.0, 60.0))
    # --motion: before tick 0 the platform must be TRACKING the run's start pose within this
    ready_timeout_s: float = field(default=30.0, metadata=rng(0.1, 600.0))
    curve_secret_key: str = ""  # this simulator's key pair file (*.key_secret); "" = no CURVE
    curve_server_key: str = ""  # the bridge's public key file (server.key)
    # the bridge's status stream (its ``bridge.status``) as this host reaches it; "" = ask
    # the bridge's control socket (``bridge.control``, loopback: the bridge on this host)
    status: str = ""


@dataclass(frozen=True)
class AxisLimits:
    """One platform axis: |position| (rad or m), |velocity| (/s), |acceleration| (/s^2),
    |jerk| (/s^3: how fast the acceleration, the force the person feels, may change)."""

    position: float = field(default=1.0, metadata=pos())
    velocity: float = field(default=1.0, metadata=pos())
    acceleration: float = field(default=1.0, metadata=pos())
    jerk: float = field(default=1.0, metadata=pos())


@dataclass(frozen=True)
class MonitorLimits:
    """The outer monitor of one axis (wider than AxisLimits): tripping it latches FAULT."""

    position: float = field(default=1.0, metadata=pos())
    velocity: float = field(default=1.0, metadata=pos())
    acceleration: float = field(default=1.0, metadata=pos())
    following_error: float = field(default=1.0, metadata=pos())
    jerk: float = field(default=1.0, metadata=pos())


@dataclass(frozen=True)
class BridgeMonitor:
    roll: MonitorLimits = field(default_factory=lambda: MonitorLimits(0.7, 1.3, 6.0, 0.15, 60.0))
    lateral: MonitorLimits = field(default_factory=lambda: MonitorLimits(4.65, 1.8, 2.5, 0.3, 15.0))


@dataclass(frozen=True)
class Envelope:
    """Plausible message values: anything outside is junk and rejected (not clamped)."""

    roll: float = field(default=1.0, metadata=pos())
    lateral: float = field(default=10.0, metadata=pos())
    roll_rate: float = field(default=10.0, metadata=pos())
    lateral_vel: float = field(default=20.0, metadata=pos())
    lateral_acc: float = field(default=50.0, metadata=pos())


@dataclass(frozen=True)
class Bridge:
    """``lrsim bridge``: the safety process between the stream and the platform."""

    endpoint: str = "tcp://127.0.0.1:5556"  # SUB socket the bridge binds
    control: str = "tcp://127.0.0.1:5557"  # REP control socket (loopback only)
    # PUB status stream (10 Hz and at every change) for a simulator on another host; "" = none
    status: str = ""
    rate_hz: float = field(default=200.0, metadata=rng(10.0, 2000.0))
    # SCHED_FIFO priority of the bridge's loop (above the simulator's tick: a person sits on
    # the platform it commands); 0: normal priority
    rt_priority: int = field(default=20, metadata=rng(0, 99))
    engage_messages: int = field(default=10, metadata=rng(1, 100000))
    stale_ms: float = field(default=100.0, metadata=rng(1.0, 10000.0))
    max_age_ms: float = field(default=50.0, metadata=rng(0.0, 10000.0))  # 0: no age check
    max_message_bytes: int = field(default=512, metadata=rng(64, 65536))
    max_seq_gap: int = field(default=1000, metadata=rng(1, 2**32))
    invalid_limit: int = field(default=10, metadata=rng(1, 100000))
    invalid_window_s: float = field(default=1.0, metadata=pos())
    max_messages_per_tick: int = field(default=200, metadata=rng(1, 100000))
    engage_velocity_fraction: float = field(default=0.5, metadata=rng(0.0, 1.0, lo_open=True))
    extrapolate_ms: float = field(default=20.0, metadata=rng(0.0, 1000.0))
    engaged_position_tol: float = field(default=0.002, metadata=pos())
    engaged_velocity_tol: float = field(default=0.02, metadata=pos())
    parked_position_tol: float = field(default=0.0005, metadata=pos())
    parked_velocity_tol: float = field(default=0.005, metadata=pos())
    platform: str = field(default="sim", metadata={"choices": _platform_names})
    udp_host: str = "127.0.0.1"
    udp_port: int = field(default=5560, metadata=rng(1, 65535))
    sim_omega: float = field(default=40.0, metadata=pos())  # servo natural frequency, rad/s
    sim_zeta: float = field(default=0.9, metadata=pos())
    roll: AxisLimits = field(default_factory=lambda: AxisLimits(0.6, 1.0, 4.0, 40.0))
    lateral: AxisLimits = field(default_factory=lambda: AxisLimits(4.5, 1.5, 2.0, 10.0))
    monitor: BridgeMonitor = field(default_factory=BridgeMonitor)
    envelope: Envelope = field(default_factory=Envelope)

    def check(self, prefix: str) -> None:
        for axis in ("roll", "lateral"):
            lim, mon = getattr(self, axis), getattr(self.monitor, axis)
            for q in ("position", "velocity", "acceleration", "jerk"):
                if getattr(mon, q) <= getattr(lim, q):
                    raise ValueError(
                        f"{prefix}.monitor.{axis}.{q}: {getattr(mon, q)!r} must be "
                        f"wider than the limit {prefix}.{axis}.{q} = {getattr(lim, q)!r}"
                    )
            # the limiter's braking argument needs full acceleration reachable (a / j s) before
            # the slowest speed cap, the engage speed (docs/MOTION.md, Limits)
            need = lim.acceleration**2 / (self.engage_velocity_fraction * lim.velocity)
            if lim.jerk < need:
                raise ValueError(
                    f"{prefix}.{axis}.jerk: {lim.jerk!r} is too small for the "
                    f"acceleration: needs >= acceleration^2 / (engage_velocity_fraction * "
                    f"velocity) = {need:.4g}"
                )


class DeviceConfig(PlantConfig, Protocol):
    """What the devices read of a run's configuration (``display`` for the mouse's window
    width: any object with ``width``)."""

    input: Input
    motion: Motion
    display: Any
