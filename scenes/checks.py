"""Conformance check of a scene, for anyone who adds one: ``check_scene(scene)`` draws a set
of states (level and rolled past 90 deg, the helicopter left of, on and right of the course,
each countdown digit, NaN) into a ``RecordingCanvas`` and raises ``ConformanceError`` when the
scene draws nothing, fails, or draws the same state two different ways. The tests run it over
every entry of ``scenes.SCENES``."""

from __future__ import annotations

import math
from typing import Any

from plant.checks import ConformanceError
from scenes.canvas import RecordingCanvas
from scenes.state import SceneState

STATES = (
    SceneState(),
    SceneState(t=17.0, phi=0.3, y=40.0, f_t=60.0, countdown=0),
    SceneState(t=30.0, phi=-1.7, y=121.92, f_t=121.92),
    SceneState(t=5.0, phi=3.1, y=-50.0, f_t=0.0, countdown=5),
    *(SceneState(t=10.0 - n, countdown=n) for n in range(1, 6)),
    SceneState(t=1.0, phi=math.nan, y=math.nan, f_t=0.0),
)


def check_scene(scene: Any, width: int = 640, height: int = 360) -> None:
    """A scene has a ``name`` and a ``draw(canvas, state)`` that draws only through the
    canvas, draws something for every state, and draws the same state the same way."""
    name = getattr(scene, "name", None)
    if not (isinstance(name, str) and name):
        raise ConformanceError(f"name: {name!r} is not a name")
    if not callable(getattr(scene, "draw", None)):
        raise ConformanceError("draw: missing")
    for state in STATES:
        logs = []
        for _ in range(2):
            canvas = RecordingCanvas(width, height)
            try:
                scene.draw(canvas, state)
            except Exception as exc:  # noqa: BLE001 - the check reports it
                raise ConformanceError(
                    f"draw: {state} raised {type(exc).__name__}: {exc}") from exc
            logs.append(canvas.calls)
        if not logs[0]:
            raise ConformanceError(f"draw: nothing drawn for {state}")
        if repr(logs[0]) != repr(logs[1]):  # repr: NaN equals itself there
            raise ConformanceError(f"draw: the same state drawn two ways: {state}")
