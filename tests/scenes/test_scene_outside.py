"""The out-of-the-window view, checked by geometry: known states rendered to a draw-call log
and to an off-screen surface, against the pinhole projection worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes import make_scene, overlay
from scenes.canvas import RecordingCanvas, clip_segment
from scenes.outside import HELI, POLE, TARGET, OutsideScene
from scenes.state import SceneState

W, H = 1280, 720
F = 640 / math.tan(math.radians(30))  # focal length for 60 deg across 1280 px
EYE = 35 * 0.3048
PITCH = math.radians(8.0)


def hand_project(dx: float, height: float, depth: float, phi: float) -> tuple[float, float]:
    """Pitch the eye down 8 deg, then roll it right by phi; pinhole at F px."""
    dy = height - EYE
    y1 = dy * math.cos(PITCH) + depth * math.sin(PITCH)
    z1 = depth * math.cos(PITCH) - dy * math.sin(PITCH)
    xc = dx * math.cos(phi) - y1 * math.sin(phi)
    yc = dx * math.sin(phi) + y1 * math.cos(phi)
    return W / 2 + F * xc / z1, H / 2 - F * yc / z1


@pytest.fixture(scope="module")
def scene(cfg) -> OutsideScene:
    return make_scene("outside", cfg)


def circles(rec: RecordingCanvas, color) -> list[tuple]:
    return [c for c in rec.of("circle") if c[1] == color]


def test_circles_at_target_and_helicopter(scene):
    st = SceneState(t=17.0, phi=0.0, y=40.0, f_t=45.0)
    rec = RecordingCanvas(W, H)
    scene.draw(rec, st)
    ((_, _, ct, rt, _),) = circles(rec, TARGET)
    ((_, _, chh, rh, _),) = circles(rec, HELI)
    # helicopter circle straight ahead, target 5 m to its right, both 36 m ahead, 3.5 m up
    z1 = 36 * math.cos(PITCH) - (3.5 - EYE) * math.sin(PITCH)
    assert chh == pytest.approx(hand_project(0.0, 3.5, 36.0, 0.0), abs=1e-9)
    assert ct == pytest.approx(hand_project(5.0, 3.5, 36.0, 0.0), abs=1e-9)
    assert ct[0] - chh[0] == pytest.approx(F * 5.0 / z1)
    assert rt == pytest.approx(F * 1.6 / z1) and rh == pytest.approx(F * 0.9 / z1)
    assert rt > 1.5 * rh > 20  # clearly visible, the target bigger
    # red is drawn after white, so it is on top when they overlap
    kinds = [c[1] for c in rec.of("circle")]
    assert kinds.index(HELI) > kinds.index(TARGET)


def test_roll_turns_the_world_anticlockwise(scene):
    phi = math.radians(10.0)
    st = SceneState(phi=phi, y=0.0, f_t=5.0)
    rec = RecordingCanvas(W, H)
    scene.draw(rec, st)
    ((_, _, ct, _, _),) = circles(rec, TARGET)
    assert ct == pytest.approx(hand_project(5.0, 3.5, 36.0, phi), abs=1e-9)
    h0, d = scene.cam.horizon(phi)
    # the horizon: straight ahead at infinity, tilted so its right end is higher
    assert h0 == pytest.approx(
        (W / 2 - F * math.tan(PITCH) * math.sin(phi), H / 2 - F * math.tan(PITCH) * math.cos(phi))
    )
    assert d[1] / d[0] == pytest.approx(-math.tan(phi))
    # far ground points land on that line
    for dx in (-2000.0, 0.0, 3000.0):
        sx, sy = hand_project(dx, 0.0, 1e7, phi)
        cross = (sx - h0[0]) * d[1] - (sy - h0[1]) * d[0]
        assert abs(cross) < 0.2


def test_poles_stand_at_course_positions(scene):
    st = SceneState(phi=0.0, y=10.0, f_t=10.0)
    quads = dict(scene.pole_quads(st))
    assert 0.0 in quads and 15.24 in quads  # every 50 ft from the start of the course
    q = quads[15.24]
    bl = hand_project(15.24 - 0.25 - 10.0, 0.0, 60.0, 0.0)
    tr = hand_project(15.24 + 0.25 - 10.0, 7.0, 60.0, 0.0)
    assert q[0] == pytest.approx(bl) and q[2] == pytest.approx(tr)
    assert quads[0.0][2][1] < q[2][1]  # the start pole is taller
    rec = RecordingCanvas(W, H)
    scene.draw(rec, st)
    red = [c[2] for c in rec.of("polygon") if c[1] == POLE]
    assert len(red) == len(quads)


def test_countdown_high_in_the_sky_clear_of_references(scene):
    """For rolls up to 25 deg and errors up to 12 m the countdown never covers a pole or a
    circle."""
    for phi_deg in (-25, -10, 0, 10, 25):
        for e in (-12.0, 0.0, 12.0):
            st = SceneState(t=7.0, phi=math.radians(phi_deg), y=60.0, f_t=60.0 + e, countdown=3)
            rec = RecordingCanvas(W, H)
            scene.draw(rec, st)
            texts = [c for c in rec.of("text") if c[1] == "3"]
            assert len(texts) == 2  # shadow + text
            x, y, w, h = texts[-1][2]
            assert y + h < H * 0.2
            for c in rec.of("circle"):
                (_cx, cy), r = c[2], c[3]
                assert cy - r > y + h
            for _, quad in scene.pole_quads(st):
                assert (
                    min(p[1] for p in quad) > y + h
                    or max(p[0] for p in quad) < x
                    or min(p[0] for p in quad) > x + w
                )


def test_no_countdown_when_hidden(scene):
    rec = RecordingCanvas(W, H)
    scene.draw(rec, SceneState(countdown=0))
    assert rec.of("text") == []


def test_pixels_on_an_offscreen_surface(cfg):
    import pygame

    from io_devices.sdl import init_pygame
    from scenes.canvas import SurfaceCanvas

    init_pygame()
    surf = pygame.Surface((W, H))
    scene = make_scene("outside", cfg)
    st = SceneState(phi=0.05, y=20.0, f_t=26.0)
    scene.draw(SurfaceCanvas(surf), st)
    tx, ty = hand_project(6.0, 3.5, 36.0, 0.05)
    hx, hy = hand_project(0.0, 3.5, 36.0, 0.05)
    assert tuple(surf.get_at((round(tx), round(ty))))[:3] == TARGET
    assert tuple(surf.get_at((round(hx), round(hy))))[:3] == HELI
    h0, _ = scene.cam.horizon(0.05)
    sky = surf.get_at((round(h0[0]), round(h0[1]) - 40))
    ground = surf.get_at((round(h0[0]), round(h0[1]) + 40))
    assert sky.b > sky.g > sky.r  # blue above
    assert ground.g > ground.r and ground.g > ground.b  # green below


def test_clip_segment():
    assert clip_segment((-10, 5), (20, 5), 10, 10) == ((0, 5), (10, 5))
    assert clip_segment((-10, -5), (-1, -5), 10, 10) is None
    a, b = clip_segment((5, 5), (5, 50), 10, 10)
    assert a == (5, 5) and b == (5, 10)


def test_overlay_score_and_message():
    rec = RecordingCanvas(W, H)
    overlay.draw_score(rec, {"rms_ey_m": 1.23456, "max_ey_m": 3.0})
    words = " ".join(c[1] for c in rec.of("text"))
    assert "RMS error  1.23 m" in words and "max error  3.00 m" in words
    rec = RecordingCanvas(W, H)
    overlay.draw_message(rec, "joystick lost", "the run was aborted")
    assert rec.of("text")[0][1] == "joystick lost"
    rec = RecordingCanvas(W, H)
    overlay.draw_score(rec, {"rms_ey_m": float("nan")})
    assert "RMS error  -" in rec.of("text")[1][1]
    assert np.isfinite(overlay.countdown_size(rec))


def test_ground_strips_are_lines_of_constant_depth_and_the_sky_starts_at_the_horizon(scene):
    phi = math.radians(15.0)
    h0, n, edges = scene.strip_edges(phi)
    assert h0 == pytest.approx(scene.cam.horizon(phi)[0])
    assert n == pytest.approx((-math.sin(phi), -math.cos(phi)))
    assert edges == sorted(edges) and len(scene._strip_colors) == len(edges) + 1
    depths = scene.GROUND_DEPTHS
    for j, z in enumerate(depths):
        for dx in (-25.0, 0.0, 40.0):  # every ground point at depth z is on edge j
            sx, sy = hand_project(dx, 0.0, z, phi)
            assert (sx - h0[0]) * n[0] + (sy - h0[1]) * n[1] == pytest.approx(edges[j], abs=1e-6)
    assert edges[len(depths)] == 0.0  # then the horizon, then the sky bands above it
    assert all(e > 0 for e in edges[len(depths) + 1 :])
    rec = RecordingCanvas(W, H)
    scene.draw(rec, SceneState(phi=phi))
    assert rec.calls[0] == ("strips", h0, n, edges, scene._strip_colors)  # drawn first


def test_rolled_sky_and_ground_pixels(cfg):
    """At 20 deg of roll the pixels far above and below the tilted horizon have the colour
    of the strip their offset falls in."""
    import pygame

    from io_devices.sdl import init_pygame
    from scenes.canvas import SurfaceCanvas

    init_pygame()
    surf = pygame.Surface((W, H), depth=32)
    scene = make_scene("outside", cfg)
    phi = math.radians(20.0)
    scene.draw(SurfaceCanvas(surf), SceneState(phi=phi, y=60.0, f_t=60.0))
    h0, n, edges = scene.strip_edges(phi)
    d = (math.cos(phi), -math.sin(phi))
    # high in the sky (clear of the hills), and just below the horizon, where the far
    # ground shows (the hills stand on the horizon, they never cover the ground)
    spots = (
        (-300.0, 150.0),
        (250.0, 60.0),
        (0.0, 120.0),
        (-300.0, -4.0),
        (0.0, -5.0),
        (250.0, -6.0),
    )
    for along, off in spots:
        x = h0[0] + along * d[0] + off * n[0]
        y = h0[1] + along * d[1] + off * n[1]
        s = (math.floor(x) + 0.5 - h0[0]) * n[0] + (math.floor(y) + 0.5 - h0[1]) * n[1]
        want = scene._strip_colors[int(np.searchsorted(edges, s, side="right"))]
        assert tuple(surf.get_at((int(x), int(y))))[:3] == want
    # well below: near, rich ground (green), between the grid lines of the course
    x, y = h0[0] - 150 * n[0], h0[1] - 150 * n[1]
    g = surf.get_at((int(x), int(y)))
    assert g.g > g.r and g.g > g.b
