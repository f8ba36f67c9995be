"""Scenes: draw a state and nothing else (out-of-the-window, schematic, score)."""
