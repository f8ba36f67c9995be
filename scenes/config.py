"""The display's section of the configuration (window, camera, score screen)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from plant.config import Target, pos, rng


def _scene_names() -> tuple[str, ...]:
    from scenes import SCENES

    return SCENES.names()


@dataclass(frozen=True)
class Display:
    scene: str = field(default="outside", metadata={"choices": _scene_names})
    width: int = field(default=1280, metadata=rng(160, 16384))
    height: int = field(default=720, metadata=rng(120, 16384))
    fullscreen: bool = False
    display_index: int = field(default=0, metadata=rng(0))
    eye_height_ft: float = field(default=35.0, metadata=pos())
    field_of_view_deg: float = field(default=60.0, metadata=rng(10.0, 170.0))
    camera_pitch_deg: float = field(default=8.0, metadata=rng(-45.0, 45.0))
    score_seconds: float = field(default=3.0, metadata=rng(0.0))
    draw_every: int = field(default=0, metadata=rng(0, 2))
    # the display's thread under SCHED_FIFO at this priority (kept below the tick's) during
    # a run whose tick has SCHED_FIFO; normal priority between runs (and in a vsync flip).
    # 0: normal priority throughout (app.display.DisplaySink._raise_priority)
    draw_priority: int = field(default=5, metadata=rng(0, 98))
    # present on the monitor's vertical sync (for monitors that tear; the flip then waits)
    vsync: bool = False
    # show every frame this much later (whole ticks): replicates the paper's ~40 ms visual
    # delay on a faster display; the motion cue is not delayed
    visual_delay_ms: float = field(default=0.0, metadata=rng(0.0, 1000.0))
    # the whole chain stick -> light as a photodiode measured it (lrsim latency-test), kept
    # in every run's header; negative: not measured
    measured_latency_ms: float = field(default=-1.0, metadata=rng(-1.0, 10000.0))
    measured_latency_note: str = ""  # how and when it was measured


class SceneConfig(Protocol):
    """What a scene reads of a run's configuration."""

    display: Display
    target: Target
