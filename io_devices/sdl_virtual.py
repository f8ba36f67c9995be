"""An SDL virtual joystick: a real SDL device made in-process, for tests and demos.

SDL (>= 2.0.14) can attach virtual joysticks that the rest of SDL, and so pygame, sees as
ordinary devices: joystick events, ``pygame.joystick.Joystick(i)``, unplug events. pygame
does not wrap the API, so we call the very SDL2 library that pygame loaded (the pygame-ce
wheel bundles it in ``site-packages/pygame_ce.libs`` on Linux, next to the pygame package
on Windows and macOS) with ``ctypes``. Loading the same file returns the same handle, so
the virtual stick lives in pygame's SDL.
"""

from __future__ import annotations

import ctypes

from io_devices.sdl import find_sdl_library  # noqa: F401 - where it lived first

SDL_JOYSTICK_TYPE_FLIGHT_STICK = 4


def _load() -> ctypes.CDLL:
    from io_devices.sdl import init_pygame

    init_pygame()
    lib = ctypes.CDLL(find_sdl_library())
    lib.SDL_JoystickAttachVirtual.argtypes = [ctypes.c_int] * 4
    lib.SDL_JoystickAttachVirtual.restype = ctypes.c_int
    lib.SDL_JoystickDetachVirtual.argtypes = [ctypes.c_int]
    lib.SDL_JoystickDetachVirtual.restype = ctypes.c_int
    lib.SDL_JoystickOpen.argtypes = [ctypes.c_int]
    lib.SDL_JoystickOpen.restype = ctypes.c_void_p
    lib.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
    lib.SDL_JoystickClose.restype = None
    lib.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
    lib.SDL_JoystickSetVirtualAxis.restype = ctypes.c_int
    lib.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
    lib.SDL_JoystickSetVirtualButton.restype = ctypes.c_int
    lib.SDL_JoystickNumAxes.argtypes = [ctypes.c_void_p]
    lib.SDL_JoystickNumAxes.restype = ctypes.c_int
    lib.SDL_NumJoysticks.restype = ctypes.c_int
    lib.SDL_GetError.restype = ctypes.c_char_p
    return lib


def axis_to_raw(value: float) -> int:
    """An axis value in [-1, 1] as SDL's signed 16-bit reading: +1 is 32767, -1 is -32768
    (the joystick source reads raw/32767, clamped)."""
    v = max(-1.0, min(1.0, float(value)))
    return -32768 if v <= -1.0 else int(round(v * 32767))


class VirtualJoystick:
    """Attach a virtual flight stick; move its axes and buttons; detach it (unplug)."""

    def __init__(self, axes: int = 2, buttons: int = 2, hats: int = 0) -> None:
        self._sdl = _load()
        self.axes = axes
        self.buttons = buttons
        self.device_index = self._sdl.SDL_JoystickAttachVirtual(
            SDL_JOYSTICK_TYPE_FLIGHT_STICK, axes, buttons, hats
        )
        if self.device_index < 0:
            raise RuntimeError(f"SDL_JoystickAttachVirtual: {self._error()}")
        self._handle = self._sdl.SDL_JoystickOpen(self.device_index)
        if not self._handle:
            self._sdl.SDL_JoystickDetachVirtual(self.device_index)
            raise RuntimeError(f"SDL_JoystickOpen: {self._error()}")
        self.attached = True

    def _error(self) -> str:
        return (self._sdl.SDL_GetError() or b"").decode(errors="replace")

    def set_axis(self, axis: int, value: float) -> None:
        """Set an axis (value in [-1, 1]); SDL reports it at the next event pump."""
        if self._sdl.SDL_JoystickSetVirtualAxis(self._handle, axis, axis_to_raw(value)) != 0:
            raise RuntimeError(f"SDL_JoystickSetVirtualAxis: {self._error()}")

    def set_button(self, button: int, pressed: bool) -> None:
        if self._sdl.SDL_JoystickSetVirtualButton(self._handle, button, int(pressed)) != 0:
            raise RuntimeError(f"SDL_JoystickSetVirtualButton: {self._error()}")

    def detach(self) -> None:
        """Unplug: SDL sends a device-removed event to everyone who has the stick open."""
        if not self.attached:
            return
        self._sdl.SDL_JoystickClose(self._handle)
        self._handle = None
        self.attached = False
        if self._sdl.SDL_JoystickDetachVirtual(self.device_index) != 0:
            raise RuntimeError(f"SDL_JoystickDetachVirtual: {self._error()}")

    def __enter__(self) -> VirtualJoystick:
        return self

    def __exit__(self, *exc: object) -> None:
        self.detach()
