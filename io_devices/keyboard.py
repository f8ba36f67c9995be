"""Development inputs: the arrow keys and the mouse (not for measurement runs).

Both follow the SDL events of the one event pump (``io_devices.sdl.PUMP``), like the
joystick source hears its unplug: KEYDOWN/KEYUP of the arrows, MOUSEMOTION's x. So what a
source reads is exactly what the window was told, whether by a person or by a test posting
real events (``pygame.event.post`` does not change SDL's key and mouse state, so a source
reading ``key.get_pressed``/``mouse.get_pos`` every tick could not be driven end to end).
SDL's state is read once, when a source starts listening: keys already held, or a pointer
already in the window, when the source is made after the events that said so were drained
(the trigger screen of a session, say).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from io_devices.config import DeviceConfig
from io_devices.sdl import PUMP, EventPump, init_pygame
from plant.stick import StickMapping


class KeyboardSource:
    """Left/right arrows move a virtual axis at ``input.keyboard_rate_per_s`` (axis units per
    second) toward -1/+1; with neither key held it returns to centre at the same rate, like a
    spring-centred stick. A rate-limited ramp, so a key press is not a step in u.

    The window losing focus releases both keys: SDL sends their key-ups then, and
    WINDOWFOCUSLOST releases them too, so no key stays held while another window has the
    keyboard (its key-up would never come here)."""

    kind = "keyboard"
    channels: tuple[str, ...] = ()

    def __init__(
        self, cfg: DeviceConfig, invert: bool | None = None, pump: EventPump = PUMP
    ) -> None:
        self.mapping = StickMapping.from_config(cfg)
        self.rate = cfg.input.keyboard_rate_per_s
        self.step = self.rate * cfg.timing.dt
        self.invert = cfg.input.invert if invert is None else invert
        self.value = 0.0
        self.left = self.right = False
        self._pygame: Any = init_pygame()
        self._pump = pump
        self._listening = False
        self._listen()

    def _listen(self) -> None:
        """Follow the pump from now on, starting from the arrows SDL holds down now (events
        already queued agree with that state: SDL applies an event before queueing it)."""
        if self._listening:
            return
        pg = self._pygame
        pressed = pg.key.get_pressed()
        self.left, self.right = bool(pressed[pg.K_LEFT]), bool(pressed[pg.K_RIGHT])
        self._pump.add(self._on_events)
        self._listening = True

    def _on_events(self, events: list) -> None:
        pg = self._pygame
        for e in events:
            if e.type == pg.KEYDOWN or e.type == pg.KEYUP:
                if e.key == pg.K_LEFT:
                    self.left = e.type == pg.KEYDOWN
                elif e.key == pg.K_RIGHT:
                    self.right = e.type == pg.KEYDOWN
            elif e.type == pg.WINDOWFOCUSLOST:
                self.left = self.right = False

    def keys(self) -> tuple[bool, bool]:
        """(left held, right held), as of the last event pump."""
        return self.left, self.right

    def advance(self, left: bool, right: bool) -> float:
        """One tick of the ramp; returns the axis value."""
        goal = float(right) - float(left)
        d = goal - self.value
        self.value += max(-self.step, min(self.step, d))
        return self.value

    def reset(self, seed: int) -> None:
        # a key held as the run starts stays held; the axis starts from centre
        self.value = 0.0
        self._listen()

    def read(self, frame: np.ndarray) -> float:
        a = self.advance(self.left, self.right)
        return self.mapping.axis_to_deflection(a, invert=self.invert)

    def close(self) -> None:
        self._pump.remove(self._on_events)
        self._listening = False

    def describe(self) -> dict:
        return {"input": "keyboard", "rate_per_s": self.rate, "invert": self.invert}


class MouseSource:
    """The mouse's horizontal position across the window: left edge -1, centre 0, right +1.

    The width is the display surface's (a fullscreen window is as wide as the screen) once a
    run starts. Until the pointer has been seen in the window the axis is centred; when it
    leaves, its last position holds (as SDL's own mouse state does)."""

    kind = "mouse"
    channels: tuple[str, ...] = ()

    def __init__(
        self,
        cfg: DeviceConfig,
        width: int | None = None,
        invert: bool | None = None,
        pump: EventPump = PUMP,
    ) -> None:
        self.mapping = StickMapping.from_config(cfg)
        self.width = cfg.display.width if width is None else width
        self.invert = cfg.input.invert if invert is None else invert
        self.x: float | None = None  # pointer x in the window; None: not seen yet
        self._pygame: Any = init_pygame()
        self._pump = pump
        self._listening = False
        self._listen()

    def _listen(self) -> None:
        """Follow the pump from now on, starting from SDL's pointer if it is in the window."""
        if self._listening:
            return
        pg = self._pygame
        self.x = float(pg.mouse.get_pos()[0]) if pg.mouse.get_focused() else None
        self._pump.add(self._on_events)
        self._listening = True

    def _on_events(self, events: list) -> None:
        motion = self._pygame.MOUSEMOTION
        for e in events:
            if e.type == motion:
                self.x = float(e.pos[0])

    def axis_of(self, x: float) -> float:
        return 2.0 * x / max(1, self.width - 1) - 1.0

    def reset(self, seed: int) -> None:
        surf = self._pygame.display.get_surface()
        if surf is not None:
            self.width = surf.get_width()
        self._listen()

    def read(self, frame: np.ndarray) -> float:
        a = 0.0 if self.x is None else self.axis_of(self.x)
        return self.mapping.axis_to_deflection(a, invert=self.invert)

    def close(self) -> None:
        self._pump.remove(self._on_events)
        self._listening = False

    def describe(self) -> dict:
        return {"input": "mouse", "width": self.width, "invert": self.invert}
