"""Stick mapping (SPEC §5), shared by every input: axis -> deflection -> u, clamped.

An axis value a in [-1, 1] (joystick, keyboard ramp, mouse) becomes the deflection
delta = a * 17 deg (rad), clamped to +-17 deg; u = 3 * delta. Sources hand the loop a
deflection; the plant's tick applies the clamp and the gain (``plant.helicopter.tick_impl``),
so a model pilot's u passes the very same clamp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from plant.config import PlantConfig


@dataclass(frozen=True)
class StickMapping:
    max_deflection_rad: float
    gain: float

    @classmethod
    def from_config(cls, cfg: PlantConfig) -> StickMapping:
        return cls(cfg.stick.max_deflection_rad, cfg.stick.gain)

    @property
    def u_max(self) -> float:
        return self.gain * self.max_deflection_rad

    def axis_to_deflection(
        self, axis: float, *, invert: bool = False, dead_zone: float = 0.0
    ) -> float:
        """Deflection (rad) of an axis reading; the dead zone is rescaled so full travel stays
        full deflection; NaN reads as neutral."""
        if not math.isfinite(axis):
            return 0.0
        a = -axis if invert else axis
        a = max(-1.0, min(1.0, a))
        if dead_zone > 0.0:
            m = abs(a)
            a = 0.0 if m <= dead_zone else math.copysign((m - dead_zone) / (1.0 - dead_zone), a)
        return a * self.max_deflection_rad

    def clamp(self, deflection: float) -> float:
        if not math.isfinite(deflection):
            return 0.0
        return max(-self.max_deflection_rad, min(self.max_deflection_rad, deflection))

    def deflection_to_u(self, deflection: float) -> float:
        return self.gain * self.clamp(deflection)

    def u_to_deflection(self, u: float) -> float:
        """The deflection a model pilot hands the loop for its wanted u (clamped later)."""
        return u / self.gain
