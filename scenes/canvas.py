"""The thin drawing interface the scenes use: a pygame surface, or a log of draw calls.

Scenes draw only through these few calls, so a test can render a known state to a
``RecordingCanvas`` and check where the circles, poles and horizon land, with no screen.
Coordinates are floats in pixels, origin top-left, y down; colours are RGB tuples.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

Color = tuple[int, int, int]
Point = tuple[float, float]
Rect = tuple[float, float, float, float]  # left, top, width, height

#: Beyond this the coordinates are clipped (SDL takes ints; far-off vertices add nothing).
_LIM = 30000.0


def _c(v: float) -> float:
    return -_LIM if v < -_LIM else _LIM if v > _LIM else v


def clip_segment(a: Point, b: Point, w: float, h: float) -> tuple[Point, Point] | None:
    """The part of segment ab inside [0, w] x [0, h] (Liang-Barsky), or None."""
    x0, y0 = a
    dx, dy = b[0] - x0, b[1] - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0), (dx, w - x0), (-dy, y0), (dy, h - y0)):
        if p == 0.0:
            if q < 0.0:
                return None
            continue
        r = q / p
        if p < 0.0:
            if r > t1:
                return None
            t0 = max(t0, r)
        else:
            if r < t0:
                return None
            t1 = min(t1, r)
    return (x0 + t0 * dx, y0 + t0 * dy), (x0 + t1 * dx, y0 + t1 * dy)


def anchored(anchor: str, pos: Point, w: float, h: float) -> Rect:
    """The rectangle of a w x h box whose ``anchor`` point ("center", "midtop", "topleft",
    "midbottom", "topright") sits at ``pos``."""
    x, y = pos
    ox = {
        "center": w / 2,
        "midtop": w / 2,
        "midbottom": w / 2,
        "topleft": 0.0,
        "topright": w,
        "midleft": 0.0,
    }[anchor]
    oy = {
        "center": h / 2,
        "midtop": 0.0,
        "midbottom": h,
        "topleft": 0.0,
        "topright": 0.0,
        "midleft": h / 2,
    }[anchor]
    return (x - ox, y - oy, w, h)


def strip_polygons(
    canvas, origin: Point, normal: Point, edges: Sequence[float], colors: Sequence[Color]
) -> None:
    """``Canvas.strips`` as one polygon a strip, each cut to the canvas (for surfaces the
    compiled fill does not take)."""
    ox, oy = origin
    nx, ny = normal
    dx, dy = ny, -nx  # along the strips
    corners = ((0.0, 0.0), (canvas.width, 0.0), (0.0, canvas.height), (canvas.width, canvas.height))
    ups = [(x - ox) * nx + (y - oy) * ny for x, y in corners]
    alo = [(x - ox) * dx + (y - oy) * dy for x, y in corners]
    lo_s, hi_s = min(ups) - 2.0, max(ups) + 2.0
    a0, a1 = min(alo) - 2.0, max(alo) + 2.0
    bounds = [lo_s, *edges, hi_s]
    for i, color in enumerate(colors):
        lo, hi = max(bounds[i], lo_s), min(bounds[i + 1], hi_s)
        if hi <= lo:
            continue
        canvas.polygon(
            color,
            [
                (ox + a * dx + s * nx, oy + a * dy + s * ny)
                for a, s in ((a0, lo), (a1, lo), (a1, hi), (a0, hi))
            ],
        )


class Canvas(Protocol):
    width: int
    height: int

    def fill(self, color: Color) -> None: ...

    def strips(
        self, origin: Point, normal: Point, edges: Sequence[float], colors: Sequence[Color]
    ) -> None:
        """Cover the whole canvas with strips perpendicular to the unit vector ``normal``: a
        point p is at offset s = (p - origin) . normal; strip i (colour ``colors[i]``) holds
        edges[i-1] <= s < edges[i] for ascending ``edges``, the first strip everything below
        edges[0] and the last everything from edges[-1] up (len(colors) = len(edges) + 1)."""
        ...

    def polygon(self, color: Color, points: Sequence[Point]) -> None: ...

    def line(
        self, color: Color, a: Point, b: Point, width: int = 1, smooth: bool = False
    ) -> None: ...

    def segments(self, color: Color, a, b) -> None:
        """Separate one-pixel lines from a[i] to b[i]; a and b are (n, 2) arrays."""
        ...

    def circle(self, color: Color, center: Point, radius: float, width: int = 0) -> None: ...

    def rect(self, color: Color, rect: Rect, width: int = 0) -> None: ...

    def text(self, text: str, pos: Point, size: int, color: Color, anchor: str = "center") -> Rect:
        """Draw text; returns the rectangle it covers."""
        ...


class SurfaceCanvas:
    """Draws on a pygame Surface (the window or an off-screen surface).

    Strips and segments go straight into the pixels of a 32-bit surface through the
    compiled fills of ``scenes.raster``; with ``compiled=False`` (or another depth) they are
    drawn with ``pygame.draw`` alone, the same picture at a few times the cost
    (``lrsim bench render`` measures both)."""

    def __init__(self, surface, compiled: bool = True) -> None:
        import pygame

        self._pg = pygame
        self.surface = surface
        self.width, self.height = surface.get_size()
        self.compiled = compiled and surface.get_bitsize() == 32
        self._fonts: dict[int, object] = {}
        self._texts: dict[tuple, object] = {}
        self._mapped: dict[tuple, object] = {}
        if self.compiled:
            from scenes import raster

            self._raster = raster

    def fill(self, color: Color) -> None:
        self.surface.fill(color)

    def _pixels(self):
        """The surface's own pixel rows as a C-contiguous (height, pitch / 4) uint32 array
        (32-bit surfaces only); the surface stays locked while the array lives."""
        import numpy as np

        surf = self.surface
        return np.frombuffer(surf.get_buffer(), dtype=np.uint32).reshape(-1, surf.get_pitch() // 4)

    def strips(
        self, origin: Point, normal: Point, edges: Sequence[float], colors: Sequence[Color]
    ) -> None:
        if len(colors) != len(edges) + 1:
            raise ValueError(f"strips: {len(edges)} edges need {len(edges) + 1} colours")
        if not self.compiled:
            strip_polygons(self, origin, normal, edges, colors)
            return
        import numpy as np

        key = tuple(colors)
        mapped = self._mapped.get(key)
        if mapped is None:
            mapped = np.array([self.surface.map_rgb(c) for c in colors], dtype=np.uint32)
            self._mapped[key] = mapped
        px = self._pixels()
        try:
            self._raster.fill_strips(px, self.width, origin, normal, edges, mapped)
        finally:
            del px  # unlocks the surface

    def polygon(self, color: Color, points: Sequence[Point]) -> None:
        lim = _LIM  # clamp only what is out of range (a call per coordinate cost 0.1 ms)
        pts = [
            (x if -lim < x < lim else _c(x), y if -lim < y < lim else _c(y)) for x, y in points
        ]
        self._pg.draw.polygon(self.surface, color, pts)

    def line(self, color: Color, a: Point, b: Point, width: int = 1, smooth: bool = False) -> None:
        seg = clip_segment(a, b, self.width - 1, self.height - 1)
        if seg is None:
            return
        a, b = seg
        if smooth and width <= 1:
            self._pg.draw.aaline(self.surface, color, a, b)
        else:
            self._pg.draw.line(self.surface, color, a, b, width)

    def segments(self, color: Color, a, b) -> None:
        if not self.compiled:
            for p, q in zip(a, b):
                self.line(color, (p[0], p[1]), (q[0], q[1]))
            return
        px = self._pixels()
        try:
            self._raster.draw_segments(px, self.width, a, b, self.surface.map_rgb(color))
        finally:
            del px

    def circle(self, color: Color, center: Point, radius: float, width: int = 0) -> None:
        c = (_c(center[0]), _c(center[1]))
        self._pg.draw.circle(self.surface, color, c, max(1.0, radius), width)
        if width == 0 and radius >= 3:  # smooth rim
            self._pg.draw.aacircle(self.surface, color, c, radius, 1)

    def rect(self, color: Color, rect: Rect, width: int = 0) -> None:
        self._pg.draw.rect(self.surface, color, self._pg.Rect(*map(round, rect)), width)

    def _font(self, size: int):
        f = self._fonts.get(size)
        if f is None:
            f = self._pg.font.Font(None, size)
            self._fonts[size] = f
        return f

    def text(self, text: str, pos: Point, size: int, color: Color, anchor: str = "center") -> Rect:
        key = (text, size, color)
        img = self._texts.get(key)
        if img is None:
            img = self._font(size).render(text, True, color)
            if len(self._texts) > 256:
                self._texts.clear()
            self._texts[key] = img
        r = anchored(anchor, pos, *img.get_size())
        self.surface.blit(img, (round(r[0]), round(r[1])))
        return r


class RecordingCanvas:
    """Logs every draw call as a tuple, for tests: ("circle", color, (x, y), r, width), ...
    Text is measured as 0.5 em per character by 0.7 em (no fonts needed)."""

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = width, height
        self.calls: list[tuple] = []

    def fill(self, color: Color) -> None:
        self.calls.append(("fill", color))

    def strips(
        self, origin: Point, normal: Point, edges: Sequence[float], colors: Sequence[Color]
    ) -> None:
        self.calls.append(
            (
                "strips",
                (float(origin[0]), float(origin[1])),
                (float(normal[0]), float(normal[1])),
                [float(e) for e in edges],
                [tuple(c) for c in colors],
            )
        )

    def polygon(self, color: Color, points: Sequence[Point]) -> None:
        self.calls.append(("polygon", color, [(float(x), float(y)) for x, y in points]))

    def line(self, color: Color, a: Point, b: Point, width: int = 1, smooth: bool = False) -> None:
        self.calls.append(
            ("line", color, (float(a[0]), float(a[1])), (float(b[0]), float(b[1])), width)
        )

    def segments(self, color: Color, a, b) -> None:
        for p, q in zip(a, b):
            self.line(color, (p[0], p[1]), (q[0], q[1]))

    def circle(self, color: Color, center: Point, radius: float, width: int = 0) -> None:
        self.calls.append(
            ("circle", color, (float(center[0]), float(center[1])), float(radius), width)
        )

    def rect(self, color: Color, rect: Rect, width: int = 0) -> None:
        self.calls.append(("rect", color, tuple(float(v) for v in rect), width))

    def text(self, text: str, pos: Point, size: int, color: Color, anchor: str = "center") -> Rect:
        r = anchored(anchor, pos, 0.5 * size * len(text), 0.7 * size)
        self.calls.append(("text", text, r, size, color))
        return r

    def of(self, kind: str) -> list[tuple]:
        return [c for c in self.calls if c[0] == kind]
