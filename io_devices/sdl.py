"""pygame/SDL start-up and the one event pump of a lab run.

Environment hints must be set before SDL's subsystems start, so every lab module goes
through ``init_pygame``. The pygame event queue is drained only through ``EventPump.pump``:
by the joystick source right before it reads the axis, by the display sink after it has
drawn the frame (``app.display``), or by ``lrsim devices --watch`` when there is no window.
The joystick's axis (``Joystick.get_axis``) is what SDL saw at the last pump; listeners get
every event of it: the joystick source's unplug watch, the keyboard and mouse sources (they
follow the arrow keys and the pointer by their events alone, so posted events drive them),
and the display's Esc.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

HINTS = {
    # Joystick events keep arriving while the window is not focused (the experimenter's
    # terminal may have focus when the run starts).
    "SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS": "1",
    "PYGAME_HIDE_SUPPORT_PROMPT": "1",
}


def init_pygame() -> Any:
    """Set the SDL hints, start pygame's display, joystick and font modules; return pygame."""
    for k, v in HINTS.items():
        os.environ.setdefault(k, v)
    import pygame

    if not pygame.display.get_init():
        pygame.display.init()  # display, events and keyboard; no audio (a lab has no use)
    if not pygame.joystick.get_init():
        pygame.joystick.init()
    if not pygame.font.get_init():
        pygame.font.init()
    return pygame


Listener = Callable[[list], None]


class EventPump:
    """Drains the pygame event queue once and hands the events to every listener."""

    def __init__(self) -> None:
        self._listeners: list[Listener] = []

    def add(self, fn: Listener) -> None:
        if fn not in self._listeners:
            self._listeners.append(fn)

    def remove(self, fn: Listener) -> None:
        if fn in self._listeners:
            self._listeners.remove(fn)

    def pump(self) -> list:
        import pygame

        events = pygame.event.get()
        for fn in list(self._listeners):
            fn(events)
        return events


#: The process's pump (SDL has one event queue per process).
PUMP = EventPump()
