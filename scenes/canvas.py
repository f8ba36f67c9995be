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


class Canvas(Protocol):
    width: int
    height: int

    def fill(self, color: Color) -> None: ...

    def polygon(self, color: Color, points: Sequence[Point]) -> None: ...

    def line(
        self, color: Color, a: Point, b: Point, width: int = 1, smooth: bool = False
    ) -> None: ...

    def circle(self, color: Color, center: Point, radius: float, width: int = 0) -> None: ...

    def rect(self, color: Color, rect: Rect, width: int = 0) -> None: ...

    def text(self, text: str, pos: Point, size: int, color: Color, anchor: str = "center") -> Rect:
        """Draw text; returns the rectangle it covers."""
        ...


class SurfaceCanvas:
    """Draws on a pygame Surface (the window or an off-screen surface)."""

    def __init__(self, surface) -> None:
        import pygame

        self._pg = pygame
        self.surface = surface
        self.width, self.height = surface.get_size()
        self._fonts: dict[int, object] = {}
        self._texts: dict[tuple, object] = {}

    def fill(self, color: Color) -> None:
        self.surface.fill(color)

    def polygon(self, color: Color, points: Sequence[Point]) -> None:
        self._pg.draw.polygon(self.surface, color, [(_c(x), _c(y)) for x, y in points])

    def line(self, color: Color, a: Point, b: Point, width: int = 1, smooth: bool = False) -> None:
        seg = clip_segment(a, b, self.width - 1, self.height - 1)
        if seg is None:
            return
        a, b = seg
        if smooth and width <= 1:
            self._pg.draw.aaline(self.surface, color, a, b)
        else:
            self._pg.draw.line(self.surface, color, a, b, width)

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

    def polygon(self, color: Color, points: Sequence[Point]) -> None:
        self.calls.append(("polygon", color, [(float(x), float(y)) for x, y in points]))

    def line(self, color: Color, a: Point, b: Point, width: int = 1, smooth: bool = False) -> None:
        self.calls.append(
            ("line", color, (float(a[0]), float(a[1])), (float(b[0]), float(b[1])), width)
        )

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
