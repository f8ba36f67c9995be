"""Scenes draw a state and nothing else: out-of-the-window view, schematic, overlays."""

from __future__ import annotations


def make_scene(name: str, cfg, width: int | None = None, height: int | None = None):
    """The scene called ``name`` ("outside" or "schematic") for a window of this size."""
    if name == "outside":
        from scenes.outside import OutsideScene

        return OutsideScene.from_config(cfg, width, height)
    if name == "schematic":
        from scenes.schematic import SchematicScene

        return SchematicScene.from_config(cfg, width, height)
    raise ValueError(f"unknown scene {name!r}")
