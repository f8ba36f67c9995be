"""The compiled fills of ``scenes.raster``, against the definition pixel by pixel, and the
canvas that uses them against the same picture drawn with pygame.draw alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from scenes.raster import draw_segments, fill_strips


def reference_strips(w, h, origin, normal, edges, colors):
    """Strip index of every pixel centre from its offset, by the definition; and how far
    each centre is from the nearest edge (px)."""
    x = np.arange(w) + 0.5
    y = np.arange(h)[:, None] + 0.5
    s = (x - origin[0]) * normal[0] + (y - origin[1]) * normal[1]
    band = np.searchsorted(np.asarray(edges), s, side="right")
    e = np.asarray(edges, dtype=float)
    gap = np.min(np.abs(s[..., None] - e), axis=-1) if e.size else np.full(s.shape, np.inf)
    return np.asarray(colors, dtype=np.uint32)[band], gap


def strips_of(w, h, pitch, origin, normal, edges, colors):
    px = np.full((h, pitch), 0xDEADBEEF, dtype=np.uint32)
    fill_strips(px, w, origin, normal, np.asarray(edges, float), np.asarray(colors, np.uint32))
    return px


@pytest.mark.parametrize("angle_deg", [0.0, 7.0, -20.0, 35.0, 90.0, -90.0, 180.0, 123.0])
def test_strips_give_every_pixel_the_colour_of_its_offset(angle_deg):
    w, h, pitch = 97, 61, 104  # a pitch wider than the row, as SDL may allocate
    a = math.radians(angle_deg)
    normal = (-math.sin(a), -math.cos(a))
    origin = (40.3, 25.7)
    edges = [-50.2, -31.0, -12.5, -3.3, 0.0, 4.1, 9.9, 22.0, 47.5]
    colors = np.arange(1, len(edges) + 2, dtype=np.uint32) * 0x010203
    px = strips_of(w, h, pitch, origin, normal, edges, colors)
    want, gap = reference_strips(w, h, origin, normal, edges, colors)
    clear = gap > 1e-9  # a centre exactly on an edge may go either way in floating point
    assert clear.mean() > 0.95
    np.testing.assert_array_equal(px[:, :w][clear], want[clear])
    assert (px[:, w:] == 0xDEADBEEF).all()  # the row padding is never written
    assert set(np.unique(px[:, :w])) <= set(colors.tolist())


def test_strips_beyond_the_window_paint_one_colour():
    px = strips_of(20, 10, 20, (10.0, -500.0), (0.0, -1.0), [1.0, 2.0], [7, 8, 9])
    assert (px == 7).all()  # every pixel is far below the first edge along n
    px = strips_of(20, 10, 20, (10.0, 5.0), (0.0, -1.0), [], [5])
    assert (px == 5).all()  # no edges: one strip covers everything


def test_strips_with_a_geometry_that_is_not_finite_paint_nothing():
    px = strips_of(8, 8, 8, (math.nan, 1.0), (0.0, -1.0), [0.0], [1, 2])
    assert (px == 0xDEADBEEF).all()
    px = strips_of(8, 8, 8, (1.0, 1.0), (0.0, -1.0), [math.inf], [1, 2])
    assert (px == 0xDEADBEEF).all()


@settings(max_examples=60, deadline=None)
@given(
    w=st.integers(1, 40),
    h=st.integers(1, 30),
    angle=st.floats(-math.pi, math.pi),
    ox=st.floats(-100, 140),
    oy=st.floats(-100, 130),
    edges=st.lists(st.floats(-200, 200), min_size=0, max_size=12),
)
def test_strips_match_the_definition_for_any_geometry(w, h, angle, ox, oy, edges):
    edges = sorted(edges)
    normal = (math.cos(angle), math.sin(angle))
    colors = np.arange(10, 11 + len(edges), dtype=np.uint32)
    px = strips_of(w, h, w + 3, (ox, oy), normal, edges, colors)
    want, gap = reference_strips(w, h, (ox, oy), normal, edges, colors)
    clear = gap > 1e-7
    np.testing.assert_array_equal(px[:, :w][clear], want[clear])
    assert (px[:, w:] == 0xDEADBEEF).all()


def segment_pixels(w, h, a, b):
    px = np.zeros((h, w + 2), dtype=np.uint32)
    draw_segments(px, w, np.array([a], float), np.array([b], float), 1)
    assert (px[:, w:] == 0).all()
    return px[:, :w]


def test_a_horizontal_segment_paints_exactly_the_pixels_it_crosses():
    px = segment_pixels(16, 8, (2.3, 4.5), (10.7, 4.5))
    ys, xs = np.nonzero(px)
    assert set(ys.tolist()) == {4}
    assert xs.tolist() == list(range(2, 11))


def test_a_segment_partly_outside_is_cut_at_the_window():
    px = segment_pixels(16, 8, (-30.0, 2.5), (5.5, 2.5))
    assert np.nonzero(px[2])[0].tolist() == list(range(0, 6))
    assert px.sum() == 6
    assert segment_pixels(16, 8, (-30.0, -2.0), (40.0, -1.0)).sum() == 0  # wholly above
    assert segment_pixels(16, 8, (math.nan, 1.0), (4.0, 4.0)).sum() == 0


@settings(max_examples=80, deadline=None)
@example(ax=0.0, ay=41.0, bx=57.0, by=25.0)  # grazes the bottom-right corner (found by CI)
@given(
    ax=st.floats(-40, 80),
    ay=st.floats(-40, 70),
    bx=st.floats(-40, 80),
    by=st.floats(-40, 70),
)
def test_segments_paint_only_pixels_on_the_line_and_leave_no_gaps(ax, ay, bx, by):
    w, h = 40, 30
    px = segment_pixels(w, h, (ax, ay), (bx, by))
    ys, xs = np.nonzero(px)
    # every painted pixel contains a point of the segment: its centre is within sqrt(2)/2
    a, b = np.array([ax, ay]), np.array([bx, by])
    d = b - a
    c = np.column_stack([xs + 0.5, ys + 0.5])
    t = np.clip(((c - a) @ d) / max(d @ d, 1e-300), 0.0, 1.0)
    dist = np.hypot(*(c - (a + t[:, None] * d)).T)
    assert (dist <= math.sqrt(0.5) + 1e-6).all()
    # every point of the segment inside the window has a painted pixel at most one away
    for u in np.linspace(0.0, 1.0, 200):
        p = a + u * d
        if 0.0 <= p[0] < w and 0.0 <= p[1] < h:
            i, j = int(p[0]), int(p[1])
            near = px[max(j - 1, 0) : j + 2, max(i - 1, 0) : i + 2]
            assert near.any(), (p, u)


def test_canvas_strips_and_segments_look_like_pygame_draw(cfg):
    """The compiled canvas and the pygame.draw one paint the same picture of a rolled
    outside view, but for pixels on the edges of strips and lines."""
    import pygame

    from io_devices.sdl import init_pygame
    from scenes import make_scene
    from scenes.canvas import SurfaceCanvas
    from scenes.state import SceneState

    init_pygame()
    scene = make_scene("outside", cfg)
    state = SceneState(phi=math.radians(18.0), y=33.0, f_t=41.0)
    pics = []
    for compiled in (True, False):
        surf = pygame.Surface((1280, 720), depth=32)
        canvas = SurfaceCanvas(surf, compiled=compiled)
        assert canvas.compiled is compiled
        scene.draw(canvas, state)
        pics.append(pygame.surfarray.array2d(surf))
    same = pics[0] == pics[1]
    # pygame rounds polygon and line ends its own way: a row or a pixel apart at some of
    # the 24 strip edges and along the grid lines (1.2 % of the window here)
    assert same.mean() > 0.98
    # where they differ, the pygame picture has the same colour within two pixels (pygame
    # steps its lines from whole-pixel ends, up to 1.5 px from ours, and lets a polygon
    # cover its edge pixels: a sliver a pixel wide between strips can vanish under it)
    xs, ys = np.nonzero(~same)
    fast, slow = pics
    unmatched = 0
    for x, y in zip(xs, ys):
        block = slow[max(x - 2, 0) : x + 3, max(y - 2, 0) : y + 3]
        unmatched += not (block == fast[x, y]).any()
    assert unmatched < 1e-4 * same.size  # a misplaced strip or line would be thousands


def test_canvas_on_a_24_bit_surface_falls_back_to_pygame_draw():
    import pygame

    from io_devices.sdl import init_pygame
    from scenes.canvas import SurfaceCanvas

    init_pygame()
    surf = pygame.Surface((64, 48), depth=24)
    canvas = SurfaceCanvas(surf)
    assert not canvas.compiled
    canvas.strips((32.0, 24.0), (0.0, -1.0), [0.0], [(0, 0, 200), (0, 200, 0)])
    assert tuple(surf.get_at((10, 40)))[:3] == (0, 0, 200)  # below the edge: strip 0
    assert tuple(surf.get_at((10, 5)))[:3] == (0, 200, 0)
    with pytest.raises(ValueError, match="2 edges need 3 colours"):
        canvas.strips((0.0, 0.0), (0.0, -1.0), [0.0, 1.0], [(0, 0, 0)])
