"""The registry of input sources: everything that can move the stick of a run.

``SOURCES`` names each source with a factory ``make(cfg, **options)`` (options: ``pilot``,
``remnant``, ``joystick``, ``axis``, ``invert``, ``replay``; each factory takes what it
needs), and whether a subject or CI can fly it live (``--input``, a protocol condition's
``input``) or it needs a recording. The factories import their device modules only when a
source is made: a headless run never imports pygame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from plant.registry import Registry


@dataclass(frozen=True)
class SourceEntry:
    make: Callable[..., Any]
    live: bool  # flown live (``--input``); False: needs a recording (replay)
    description: str


def _joystick(cfg, *, joystick=None, axis=None, invert=None, **_: Any):
    from io_devices.joystick import JoystickSource

    return JoystickSource(cfg, index=joystick, axis=axis, invert=invert)


def _keyboard(cfg, *, invert=None, **_: Any):
    from io_devices.keyboard import KeyboardSource

    return KeyboardSource(cfg, invert=invert)


def _mouse(cfg, *, invert=None, **_: Any):
    from io_devices.keyboard import MouseSource

    return MouseSource(cfg, invert=invert)


def _model(cfg, *, pilot=None, remnant=None, **_: Any):
    from pilot_models.model_pilot import ModelPilot

    return ModelPilot(cfg, model=pilot, remnant=remnant)


def _replay(cfg, *, replay=None, **_: Any):
    from sessions.replay import ReplaySource

    if replay is None:
        raise ValueError("a replay source needs a recording (RunData or a path)")
    return ReplaySource(replay)


SOURCES: Registry[SourceEntry] = Registry("input")
SOURCES.register("joystick", SourceEntry(_joystick, True, "a joystick axis through SDL"))
SOURCES.register("keyboard", SourceEntry(_keyboard, True, "the arrow keys (development)"))
SOURCES.register("mouse", SourceEntry(_mouse, True, "the mouse's x across the window"))
SOURCES.register("model", SourceEntry(_model, True, "the paper's model pilot"))
SOURCES.register("replay", SourceEntry(_replay, False, "the stick of a recorded run"))


def live_inputs() -> tuple[str, ...]:
    """The inputs a run can be flown with (``--input``, protocol conditions)."""
    return tuple(n for n, e in SOURCES.items() if e.live)
