"""The Fig. 2 schematic: aircraft symbol at y rolled by phi, target dot at f_t, red poles."""

from __future__ import annotations

import math

import pytest

from scenes import make_scene
from scenes.canvas import RecordingCanvas
from scenes.schematic import POLE, WHITE
from scenes.state import SceneState


def test_symbol_target_and_poles(cfg):
    sc = make_scene("schematic", cfg, 1280, 720)
    D = cfg.target.distance_m
    scale = 1280 / (1.36 * D)
    st = SceneState(phi=math.radians(15), y=30.0, f_t=36.0, countdown=2)
    rec = RecordingCanvas(1280, 720)
    sc.draw(rec, st)
    dots = [c for c in rec.of("circle") if c[1] == WHITE]
    assert len(dots) == 1
    assert dots[0][2][0] == pytest.approx((36.0 + 0.18 * D) * scale)
    parts = sc.aircraft_points(st)
    (ax, ay), (bx, by) = parts["rotor"][:2]  # the rotor's top edge, left to right
    cx = (30.0 + 0.18 * D) * scale
    # the rotor sits 1.6 units above the symbol's centre, which is at y: rolled about that centre
    mid_x = sum(p[0] for p in parts["rotor"]) / 4
    assert mid_x == pytest.approx(cx + 1.6 * sc.sym * math.sin(math.radians(15)))
    assert by > ay  # right roll: right rotor tip lower on the screen
    assert math.atan2(by - ay, bx - ax) == pytest.approx(math.radians(15))
    poles = [c for c in rec.of("rect") if c[1] == POLE]
    assert len(poles) == len(sc.course.pole_positions())
    lefts = sorted(r[2][0] + r[2][2] / 2 for r in poles)
    assert lefts[1] - lefts[0] == pytest.approx(15.24 * scale)
    assert any(c[1] == "2" for c in rec.of("text"))
