"""The plant's sections of the configuration (timing, target, disturbance, helicopter, stick)
as frozen dataclasses, and the field conventions every section of lrsim follows.

Each package owns the dataclasses of its own sections; ``sessions.config`` composes them into
the whole ``Config`` and builds them from YAML with file and line. A field's ``metadata``
gives its allowed range (``rng``/``pos``) or its choices; a section's ``check(prefix)``
states the rules that span fields, raising ``ValueError`` with the key at fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol


def rng(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False) -> dict:
    """Field metadata: the value must lie within [lo, hi] ((lo, hi] with ``lo_open``)."""
    return {"min": lo, "max": hi, "lo_open": lo_open}


def pos() -> dict:
    """Field metadata: the value must be > 0."""
    return rng(0.0, None, lo_open=True)


#: Bounds of a run's size (every buffer is sized from them: the recorder's ring, the frames):
#: a tick rate up to 1 kHz (ten times the paper's) and a run of up to a day, as the CLI's
#: --duration.
MAX_RATE_HZ = 1000.0
MAX_DURATION_S = 24 * 3600.0


@dataclass(frozen=True)
class Timing:
    rate_hz: float = field(default=100.0, metadata=rng(1.0, MAX_RATE_HZ))
    duration_s: float = field(default=60.0, metadata=rng(0.0, MAX_DURATION_S, lo_open=True))
    measurement_start_s: float = field(default=5.0, metadata=rng(0.0, MAX_DURATION_S))
    block_s: float = field(default=0.5, metadata=rng(0.0, 1.0, lo_open=True))
    # a real-time run's tick thread under SCHED_FIFO at this priority, its memory locked
    # (app.clock.RealTime); 0: normal priority
    rt_priority: int = field(default=10, metadata=rng(0, 99))

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    def ticks(self, duration_s: float | None = None) -> int:
        """Number of ticks of a run of ``duration_s`` (default: the configured duration)."""
        d = self.duration_s if duration_s is None else duration_s
        return int(round(d * self.rate_hz))


@dataclass(frozen=True)
class Target:
    distance_m: float = field(default=121.92, metadata=rng())
    reposition_s: float = field(default=15.0, metadata=pos())
    onsets_s: tuple[float, ...] = (10.0, 35.0)
    directions: tuple[float, ...] = (1.0, -1.0)
    countdown_s: float = field(default=5.0, metadata=rng(0.0))

    def check(self, prefix: str) -> None:
        if len(self.onsets_s) != len(self.directions):
            raise ValueError(f"{prefix}: onsets_s and directions must have equal length")


@dataclass(frozen=True)
class Disturbance:
    gain: float = field(default=4.0, metadata=rng(0.0, 90.0))  # deg, as --disturbance-std
    period_s: float = field(default=55.0, metadata=pos())
    harmonics: tuple[int, ...] = (3, 5, 7, 11, 17, 23, 31, 41, 53, 71, 87)
    amplitudes: tuple[float, ...] = (0.7,) * 4 + (0.07,) * 7
    phases_rad: tuple[float, ...] = (
        3.0164,
        3.6567,
        1.6974,
        4.8099,
        4.9964,
        1.1742,
        3.0773,
        2.7997,
        4.0609,
        4.4571,
        4.7418,
    )

    @property
    def unit_std_deg(self) -> float:
        """Standard deviation of the sum of sines at gain 1 (deg): sqrt(sum A^2 / 2)."""
        return math.sqrt(sum(a * a for a in self.amplitudes) / 2.0)

    def check(self, prefix: str) -> None:
        if len({len(self.harmonics), len(self.amplitudes), len(self.phases_rad)}) != 1:
            raise ValueError(
                f"{prefix}: harmonics, amplitudes and phases_rad must have equal length"
            )


@dataclass(frozen=True)
class Helicopter:
    K_c_phi: float = field(default=1.2, metadata=pos())
    K_c_y: float = field(default=9.81, metadata=pos())


@dataclass(frozen=True)
class Stick:
    gain: float = field(default=3.0, metadata=pos())
    max_deflection_deg: float = field(default=17.0, metadata=rng(0.0, 90.0, lo_open=True))

    @property
    def max_deflection_rad(self) -> float:
        return math.radians(self.max_deflection_deg)


class PlantConfig(Protocol):
    """What the plant reads of a run's configuration (any object with these sections, e.g.
    the whole ``sessions.config.Config``)."""

    timing: Timing
    target: Target
    disturbance: Disturbance
    helicopter: Helicopter
    stick: Stick
