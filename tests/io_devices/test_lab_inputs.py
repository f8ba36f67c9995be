"""Keyboard ramp and mouse mapping, their pump listeners; the Esc key through the real SDL
event queue (whole keyboard and mouse runs: ``test_lab_keyboard_mouse``)."""

from __future__ import annotations

import math

import pytest

from app.loop import SinkBase
from app.runs import Rig, RunSpec, fly, open_window
from io_devices.keyboard import KeyboardSource, MouseSource
from io_devices.sdl import EventPump

DEG17 = math.radians(17.0)


def test_keyboard_ramp_is_rate_limited(cfg):
    src = KeyboardSource(cfg)  # 2 axis units per second at 100 Hz: 0.02 per tick
    vals = [src.advance(False, True) for _ in range(60)]
    assert vals[0] == pytest.approx(0.02)
    assert vals[49] == pytest.approx(1.0) and vals[59] == 1.0
    back = [src.advance(False, False) for _ in range(25)]
    assert back[24] == pytest.approx(0.5)
    both = src.advance(True, True)  # both keys: back towards centre
    assert both == pytest.approx(0.48)
    src.reset(0)
    assert src.value == 0.0


def test_keyboard_source_reads_deflection(cfg):
    src = KeyboardSource(cfg, invert=True)
    src.value = 0.5
    assert src.mapping.axis_to_deflection(src.advance(False, False), invert=True) == pytest.approx(
        -0.48 * DEG17
    )


def test_mouse_maps_width_to_full_travel(cfg):
    src = MouseSource(cfg, width=1281)
    assert src.axis_of(0) == -1.0 and src.axis_of(640) == 0.0 and src.axis_of(1280) == 1.0


@pytest.mark.parametrize("make", [KeyboardSource, MouseSource])
def test_sources_listen_until_closed(cfg, make):
    """A closed source leaves the pump (a session makes one per run); reset listens again."""
    pump = EventPump()
    src = make(cfg, pump=pump)
    assert pump._listeners == [src._on_events]
    src.reset(0)
    assert len(pump._listeners) == 1
    src.close()
    assert pump._listeners == []
    src.reset(1)
    assert pump._listeners == [src._on_events]
    src.close()


class PressEsc(SinkBase):
    def __init__(self, at: int) -> None:
        self.at = at

    def on_frame(self, k, frame):
        if k == self.at:
            import pygame

            pygame.event.post(
                pygame.event.Event(
                    pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0, unicode="\x1b", scancode=41
                )
            )


def test_escape_stops_the_run(cfg):
    from pilot_models.model_pilot import ModelPilot

    c = cfg.replace(**{"display.score_seconds": 0.0, "display.width": 320, "display.height": 180})
    spec = RunSpec(c, input="model", realtime=True, window=True, duration_s=2.0)
    with Rig(window=open_window(c)) as rig:
        out = fly(spec, rig, source=ModelPilot(c), sinks=[PressEsc(10)])
    assert not out.complete and out.reason == "stopped by operator"
    assert out.ticks == 11  # posted at tick 10 by a later sink; the pump of tick 11 sees it
