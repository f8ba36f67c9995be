"""pygame/SDL start-up and the one event pump of a lab run.

Environment hints must be set before SDL's subsystems start, so every lab module goes
through ``init_pygame``. The pygame event queue is drained only through ``EventPump.pump``:
by the joystick source right before it reads the axis, by the display sink after it has
handed a frame over (``app.display``), by the still screens, or by ``lrsim devices --watch``
when there is no window. Listeners get every event of a pump: the joystick source's unplug
watch, the keyboard and mouse sources (they follow the arrow keys and the pointer by their
events alone, so posted events drive them), and the display's Esc.

SDL_PumpEvents (the system's input into SDL's queue) may be called only on the thread that
started SDL's video (``VIDEO_THREAD``). During a run with a window the loop ticks on a
thread of its own while that thread presents frames: there ``pump`` only drains the queue
(SDL's queue may be read from any thread), the window's thread gathers the input into it
between flips (``gather``), and a joystick read brings SDL's joystick state up to date with
``SDL_JoystickUpdate`` first (``update_joysticks``). So the axis is microseconds old on
either thread, and events reach the listeners at the same point of a tick as without a
window (a posted event at the next tick's drain).
"""

from __future__ import annotations

import os
import sys
import threading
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

    global VIDEO_THREAD
    if not pygame.display.get_init():
        pygame.display.init()  # display, events and keyboard; no audio (a lab has no use)
        VIDEO_THREAD = threading.get_ident()
    if not pygame.joystick.get_init():
        pygame.joystick.init()
    if not pygame.font.get_init():
        pygame.font.init()
    return pygame


Listener = Callable[[list], None]

#: The thread that started SDL's video: the only one that may pump SDL's events (and, with
#: the window, draw and flip). The main thread until ``init_pygame`` says otherwise.
VIDEO_THREAD = threading.main_thread().ident


def on_video_thread() -> bool:
    return threading.get_ident() == VIDEO_THREAD


_JOYSTICK_UPDATE: Callable[[], None] | None = None


def joystick_update() -> Callable[[], None]:
    """``SDL_JoystickUpdate`` of the SDL library pygame loaded (ctypes: pygame does not wrap
    it). SDL's joystick calls take SDL's joystick lock (SDL >= 2.0.7), so the tick's thread
    may call it while the window's thread pumps events; its events (an unplug) go into
    SDL's queue."""
    global _JOYSTICK_UPDATE
    if _JOYSTICK_UPDATE is None:
        import ctypes

        fn = ctypes.CDLL(find_sdl_library()).SDL_JoystickUpdate
        fn.argtypes = []
        fn.restype = None
        _JOYSTICK_UPDATE = fn
    return _JOYSTICK_UPDATE


def find_sdl_library() -> str:
    """The path of the SDL2 shared library that pygame uses (the pygame-ce wheel bundles it
    in ``site-packages/pygame_ce.libs`` on Linux, next to the pygame package on Windows and
    macOS); loading the same file again returns pygame's own handle."""
    import glob

    import pygame

    pkg = os.path.dirname(pygame.__file__)
    site = os.path.dirname(pkg)
    patterns = [
        os.path.join(site, "pygame_ce.libs", "libSDL2-*.so*"),
        os.path.join(site, "pygame.libs", "libSDL2-*.so*"),
        os.path.join(pkg, ".dylibs", "libSDL2*.dylib"),
        os.path.join(pkg, "SDL2.dll"),
        os.path.join(pkg, "libSDL2*.so*"),
    ]
    for pat in patterns:
        hits = sorted(glob.glob(pat))
        if hits:
            return hits[0]
    # A pygame built against the system SDL: the loaded library is found by name.
    name = {"win32": "SDL2.dll", "darwin": "libSDL2.dylib"}.get(sys.platform, "libSDL2-2.0.so.0")
    return name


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
        """Drain SDL's queue and hand the events to every listener. On the video thread
        SDL gathers the system's input first (SDL_PumpEvents); on any other (the tick's,
        while the window's thread presents) the queue is only drained: SDL_PumpEvents
        belongs to the video thread, which calls ``gather`` between its flips, and SDL's
        queue itself may be read from any thread."""
        import pygame

        events = pygame.event.get(pump=on_video_thread())
        for fn in list(self._listeners):
            fn(events)
        return events

    def gather(self) -> None:
        """SDL_PumpEvents alone, on the video thread: the system's input into SDL's queue,
        which the loop's thread drains at its next tick (``pump``)."""
        import pygame

        pygame.event.pump()

    def update_joysticks(self) -> list:
        """SDL's joystick state brought up to date right before a read, then ``pump``: on
        the video thread the pump does it, on the tick's thread SDL_JoystickUpdate (its
        events, an unplug, are then in the queue the pump drains)."""
        if not on_video_thread():
            joystick_update()()
        return self.pump()


#: The process's pump (SDL has one event queue per process).
PUMP = EventPump()
