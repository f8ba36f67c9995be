"""The pilot model's sections of the configuration (``pilot``, ``remnant``).

``pilot.sets`` is the registry of pilot parameter sets: Table 1's FB, RFF, LFF and RLFF by
default, and any set a user's YAML adds; every command, protocol and analysis reads the
names from here (``pilot_sets``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from plant.config import PlantConfig, pos, rng


@dataclass(frozen=True)
class FeedforwardSet:
    K_t_y: float = field(default=0.0, metadata=rng(0.0, 10.0))
    K_t_phi: float = field(default=0.0, metadata=rng(0.0, 10.0))


#: Table 1 of the paper: the feedforward gains of the four model pilots.
DEFAULT_SETS = {
    "FB": FeedforwardSet(0.0, 0.0),
    "RFF": FeedforwardSet(0.0, 1.0),
    "LFF": FeedforwardSet(1.0, 0.0),
    "RLFF": FeedforwardSet(1.0, 1.0),
}


@dataclass(frozen=True)
class Pilot:
    model: str = "RLFF"
    K_e_phi: float = field(default=2.5, metadata=rng(0.0))
    tau_e_phi_s: float = field(default=0.25, metadata=rng(0.0, 2.0))
    K_e_y: float = field(default=0.15, metadata=rng(0.0))
    T_e_y_s: float = field(default=1.0, metadata=rng(0.0))
    tau_e_y_s: float = field(default=0.1, metadata=rng(0.0, 2.0))
    omega_nms: float = field(default=12.0, metadata=pos())
    zeta_nms: float = field(default=0.2, metadata=pos())
    K_c_phi_inverse: float = field(default=1.2, metadata=pos())
    K_c_y_inverse: float = field(default=9.81, metadata=pos())
    sets: dict[str, FeedforwardSet] = field(default_factory=lambda: dict(DEFAULT_SETS))

    @property
    def feedforward(self) -> FeedforwardSet:
        return self.sets[self.model]

    def check(self, prefix: str) -> None:
        if self.model not in self.sets:
            raise ValueError(f"{prefix}.model: {self.model!r} is not one of {', '.join(self.sets)}")


@dataclass(frozen=True)
class Remnant:
    enabled: bool = True
    K_n: float = field(default=0.2, metadata=rng(0.0))
    omega_n: float = field(default=12.7, metadata=pos())
    zeta_n: float = field(default=0.26, metadata=pos())
    # spectral density of the white noise w (rad^2 s, two-sided): variance per tick is
    # intensity / dt, whatever the tick rate (SPEC §7, pilot_models/remnant.py)
    intensity: float = field(default=0.02464, metadata=rng(0.0))


class PilotConfig(PlantConfig, Protocol):
    """What the model pilot reads of a run's configuration."""

    pilot: Pilot
    remnant: Remnant


def pilot_sets(cfg: PilotConfig) -> tuple[str, ...]:
    """The names of the pilot parameter sets of this configuration, in their order."""
    return tuple(cfg.pilot.sets)
