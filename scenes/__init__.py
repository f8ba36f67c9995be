"""Scenes draw a state and nothing else: out-of-the-window view, schematic, overlays.

``SCENES`` is the registry of scenes (``display.scene``, ``--scene``): a name and a factory
``(cfg, width, height) -> scene``, imported only when the scene is made.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from plant.registry import Registry

SceneFactory = Callable[[Any, "int | None", "int | None"], Any]

#: name -> factory(cfg, width, height); a new scene is one module plus one line here.
SCENES: Registry[SceneFactory] = Registry("scene")


def _outside(cfg, width=None, height=None):
    from scenes.outside import OutsideScene

    return OutsideScene.from_config(cfg, width, height)


def _schematic(cfg, width=None, height=None):
    from scenes.schematic import SchematicScene

    return SchematicScene.from_config(cfg, width, height)


SCENES.register("outside", _outside)
SCENES.register("schematic", _schematic)


def make_scene(name: str, cfg, width: int | None = None, height: int | None = None):
    """The scene called ``name`` for a window of this size."""
    return SCENES.get(name)(cfg, width, height)
