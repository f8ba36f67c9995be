"""Development inputs: the arrow keys and the mouse (not for measurement runs).

Both read device state that SDL updated at the last event pump (``io_devices.sdl``).
"""

from __future__ import annotations

import numpy as np

from app.config import Config
from io_devices.sdl import init_pygame
from plant.stick import StickMapping


class KeyboardSource:
    """Left/right arrows move a virtual axis at ``input.keyboard_rate_per_s`` (axis units per
    second) toward -1/+1; with neither key held it returns to centre at the same rate, like a
    spring-centred stick. A rate-limited ramp, so a key press is not a step in u."""

    kind = "keyboard"
    channels: tuple[str, ...] = ()

    def __init__(self, cfg: Config, invert: bool | None = None) -> None:
        self.mapping = StickMapping.from_config(cfg)
        self.rate = cfg.input.keyboard_rate_per_s
        self.step = self.rate * cfg.timing.dt
        self.invert = cfg.input.invert if invert is None else invert
        self.value = 0.0
        self._pygame = init_pygame()

    def keys(self) -> tuple[bool, bool]:
        """(left held, right held)."""
        pressed = self._pygame.key.get_pressed()
        return bool(pressed[self._pygame.K_LEFT]), bool(pressed[self._pygame.K_RIGHT])

    def advance(self, left: bool, right: bool) -> float:
        """One tick of the ramp; returns the axis value."""
        goal = float(right) - float(left)
        d = goal - self.value
        self.value += max(-self.step, min(self.step, d))
        return self.value

    def reset(self, seed: int) -> None:
        self.value = 0.0

    def read(self, frame: np.ndarray) -> float:
        a = self.advance(*self.keys())
        return self.mapping.axis_to_deflection(a, invert=self.invert)

    def close(self) -> None:
        pass

    def describe(self) -> dict:
        return {"input": "keyboard", "rate_per_s": self.rate}


class MouseSource:
    """The mouse's horizontal position across the window: left edge -1, centre 0, right +1."""

    kind = "mouse"
    channels: tuple[str, ...] = ()

    def __init__(self, cfg: Config, width: int | None = None, invert: bool | None = None):
        self.mapping = StickMapping.from_config(cfg)
        self.width = cfg.display.width if width is None else width
        self.invert = cfg.input.invert if invert is None else invert
        self._pygame = init_pygame()

    def axis_of(self, x: float) -> float:
        return 2.0 * x / max(1, self.width - 1) - 1.0

    def reset(self, seed: int) -> None:
        surf = self._pygame.display.get_surface()
        if surf is not None:
            self.width = surf.get_width()

    def read(self, frame: np.ndarray) -> float:
        x, _ = self._pygame.mouse.get_pos()
        return self.mapping.axis_to_deflection(self.axis_of(x), invert=self.invert)

    def close(self) -> None:
        pass

    def describe(self) -> dict:
        return {"input": "mouse", "width": self.width}
