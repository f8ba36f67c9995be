"""The small state a scene draws, built from a frame; scenes never see the loop or plant."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant import channels as ch


@dataclass(frozen=True)
class SceneState:
    t: float = 0.0
    phi: float = 0.0  # rad, positive = rolled right
    y: float = 0.0  # m, helicopter lateral position, positive right
    f_t: float = 0.0  # m, target position
    countdown: int = 0  # whole seconds to the next onset, 0 = hidden

    @property
    def e_y(self) -> float:
        return self.f_t - self.y

    @classmethod
    def from_frame(cls, frame: np.ndarray, countdown: int = 0) -> SceneState:
        return cls(
            t=float(frame[ch.T]),
            phi=float(frame[ch.PHI]),
            y=float(frame[ch.Y]),
            f_t=float(frame[ch.F_T]),
            countdown=int(countdown),
        )
