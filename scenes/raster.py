"""Compiled fills for the few things a scene draws over the whole window.

The outside view's sky and ground are strips parallel to the horizon. As pygame polygons a
rolled strip costs one scan line per screen row it touches, for each of ~24 strips (1.5 to
3.5 ms a frame at 1280x720); filled here row by row in one pass, as runs of one colour, the
whole window costs about as much as one ``Surface.fill``. The fills release the interpreter
(``nogil``): the display draws beside the loop's thread, which must never wait long for it.
"""

from __future__ import annotations

import math

import numpy as np

from plant.jit import njit


@njit(nogil=True)
def fill_strips_impl(px, w, ox, oy, nx, ny, edges, colors):
    """Paint the first ``w`` pixels of every row of ``px`` (a C-contiguous (height, pitch)
    uint32 view of a 32-bit surface, so each run is one vectorised store) with the colour of
    its strip. A pixel centre p lies at offset s = (p - o) . n along the unit
    normal n; strip i is edges[i-1] <= s < edges[i] (edges ascending), strip 0 everything
    below edges[0], the last strip everything from edges[-1] up."""
    h = px.shape[0]
    m = edges.size
    if abs(nx) < 1e-12:  # strips along the rows: one colour a row
        nx = 0.0
    for row in range(h):
        line = px[row]
        a = (0.5 - ox) * nx + (row + 0.5 - oy) * ny  # offset at the centre of pixel (0, row)
        b = 0
        while b < m and a >= edges[b]:
            b += 1
        x = 0
        while x < w:
            # the first pixel past strip b along the row; the strips a row crosses follow
            # one another in order, so the next one is b + 1 (offset rising) or b - 1
            if nx > 0.0 and b < m:
                end_f = math.ceil(min(max((edges[b] - a) / nx, -1.0), w + 1.0))
                nb = b + 1
            elif nx < 0.0 and b > 0:
                end_f = math.floor(min(max((edges[b - 1] - a) / nx, -1.0), w + 1.0)) + 1
                nb = b - 1
            else:
                end_f = w
                nb = b
            end = int(min(max(end_f, x), w))
            line[x:end] = colors[b]  # a slice of a row view: vectorised (an index loop is not)
            x = end
            b = nb


def fill_strips(
    px: np.ndarray, width: int, origin, normal, edges: np.ndarray, colors: np.ndarray
) -> None:
    """Fill a pixel view with strips perpendicular to ``normal`` (see ``fill_strips_impl``);
    a geometry that is not finite paints nothing."""
    edges = np.ascontiguousarray(edges, dtype=np.float64)
    geometry = (*origin, *normal)
    if not (all(math.isfinite(v) for v in geometry) and np.isfinite(edges).all()):
        return
    fill_strips_impl(
        px,
        int(width),
        float(origin[0]),
        float(origin[1]),
        float(normal[0]),
        float(normal[1]),
        edges,
        np.ascontiguousarray(colors, dtype=np.uint32),
    )


@njit(nogil=True)
def draw_segments_impl(px, w, x0, y0, x1, y1, color):
    """One-pixel lines from (x0[i], y0[i]) to (x1[i], y1[i]) on the first ``w`` columns of
    ``px`` (as in ``fill_strips_impl``; pixel (i, j) covers [i, i+1) x [j, j+1)): each is cut
    to the window (Liang-Barsky), then stepped at most one pixel at a time along its longer
    axis, every step painting the pixel it lands in."""
    h = px.shape[0]
    xmax, ymax = float(w), float(h)
    for k in range(x0.size):
        ax, ay = x0[k], y0[k]
        dx, dy = x1[k] - ax, y1[k] - ay
        if not (
            math.isfinite(ax) and math.isfinite(ay) and math.isfinite(dx) and math.isfinite(dy)
        ):
            continue  # nothing sensible to draw (and no endless stepping)
        t0, t1 = 0.0, 1.0
        ok = True
        for j in range(4):
            if j == 0:
                p, q = -dx, ax
            elif j == 1:
                p, q = dx, xmax - ax
            elif j == 2:
                p, q = -dy, ay
            else:
                p, q = dy, ymax - ay
            if p == 0.0:
                if q < 0.0:
                    ok = False
                continue
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
        if not ok or t0 > t1:
            continue
        sx, sy = ax + t0 * dx, ay + t0 * dy
        ex, ey = ax + t1 * dx, ay + t1 * dy
        n = int(math.ceil(max(abs(ex - sx), abs(ey - sy))))
        if n == 0:
            n = 1
        stx, sty = (ex - sx) / n, (ey - sy) / n
        for i in range(n + 1):
            # the cut segment lies in [0, w] x [0, h]: a point on the far edge (x = w or
            # y = h, or a rounding error past it) belongs to the last pixel, so a segment that
            # only grazes a corner still paints the pixel it crosses
            xi = min(max(int(math.floor(sx + i * stx)), 0), w - 1)
            yi = min(max(int(math.floor(sy + i * sty)), 0), h - 1)
            px[yi, xi] = color


def draw_segments(px: np.ndarray, width: int, a: np.ndarray, b: np.ndarray, color: int) -> None:
    """Draw the segments a[i] -> b[i] ((n, 2) arrays of pixels), see ``draw_segments_impl``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    draw_segments_impl(
        px,
        int(width),
        np.ascontiguousarray(a[:, 0]),
        np.ascontiguousarray(a[:, 1]),
        np.ascontiguousarray(b[:, 0]),
        np.ascontiguousarray(b[:, 1]),
        np.uint32(color),
    )
