"""The replay's time bar: elapsed / total, the onsets and the measurement start marked, the
current e_y, drawn over a scene along the bottom of the window.

It draws through the canvas only, so a test can read its geometry from a
``RecordingCanvas`` log; ``Overlaid`` puts it over any scene without the display sink
knowing (the sink draws one "scene", whatever it is made of).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from scenes.canvas import Canvas, Rect
from scenes.state import SceneState

PANEL = (18, 26, 38)  # backdrop behind bar and text, so both read over sky or ground
TRACK = (70, 80, 96)  # the whole run
FILL = (90, 170, 255)  # elapsed
MISSING = (110, 40, 40)  # planned but not on disk (a torn file)
ONSET = (255, 214, 90)  # reposition onsets
WINDOW = (150, 230, 150)  # measurement start
TEXT = (255, 255, 255)

#: Layout as fractions of the window: side margins, bar height, gap under the bar.
MARGIN_X = 0.03
BAR_H = 0.022
BOTTOM = 0.025


def _fmt_e(v: float) -> str:
    return "e_y -" if not math.isfinite(v) else f"e_y {v:+.2f} m"


class TimeBar:
    """Overlay with ``draw(canvas, state)``. ``total_s`` is the run's planned length;
    ``recorded_s`` (if shorter) where the file ends; ``speed`` is shown when not 1."""

    name = "timebar"

    def __init__(
        self,
        total_s: float,
        onsets_s: Sequence[float] = (),
        measurement_start_s: float | None = None,
        *,
        recorded_s: float | None = None,
        speed: float = 1.0,
    ) -> None:
        if not total_s > 0:
            raise ValueError("total_s must be > 0")
        self.total_s = float(total_s)
        self.onsets_s = tuple(float(t) for t in onsets_s if 0.0 <= t <= total_s)
        self.measurement_start_s = measurement_start_s
        self.recorded_s = recorded_s
        self.speed = float(speed)

    def track(self, canvas: Canvas) -> Rect:
        """The bar's rectangle (left, top, width, height) in this canvas."""
        w, h = canvas.width, canvas.height
        bh = max(6.0, BAR_H * h)
        left = MARGIN_X * w
        return (left, h - BOTTOM * h - bh, w - 2 * left, bh)

    def x_of(self, canvas: Canvas, t: float) -> float:
        """Screen x of run time t on the bar (clamped to the bar)."""
        left, _, width, _ = self.track(canvas)
        return left + width * min(1.0, max(0.0, t / self.total_s))

    def draw(self, canvas: Canvas, state: SceneState) -> None:
        left, top, width, bh = self.track(canvas)
        size = max(12, int(2.2 * bh))
        pad = 0.6 * bh
        canvas.rect(PANEL, (left - pad, top - size - pad, width + 2 * pad, bh + size + 2 * pad))
        canvas.rect(TRACK, (left, top, width, bh))
        if self.recorded_s is not None and self.recorded_s < self.total_s:
            x_end = self.x_of(canvas, self.recorded_s)
            canvas.rect(MISSING, (x_end, top, left + width - x_end, bh))
        x = self.x_of(canvas, state.t)
        canvas.rect(FILL, (left, top, x - left, bh))
        if self.measurement_start_s is not None and 0 < self.measurement_start_s < self.total_s:
            xm = self.x_of(canvas, self.measurement_start_s)
            canvas.line(WINDOW, (xm, top - 0.4 * bh), (xm, top + 1.4 * bh), 2)
        for t in self.onsets_s:
            xo = self.x_of(canvas, t)
            canvas.line(ONSET, (xo, top - 0.5 * bh), (xo, top + 1.5 * bh), 3)
        text_y = top - 0.3 * bh - 0.75 * size  # a line of text above the bar
        label = f"{state.t:.2f} / {self.total_s:.2f} s"
        if self.speed != 1.0:
            label += f"   x{self.speed:g}"
        canvas.text(label, (left, text_y), size, TEXT, "topleft")
        canvas.text(_fmt_e(state.e_y), (left + width, text_y), size, ONSET, "topright")


class Overlaid:
    """A scene with overlays drawn over it, in order; it keeps the scene's ``name`` (the
    display sink's stats and screenshot names)."""

    def __init__(self, scene, *overlays) -> None:
        self.scene = scene
        self.overlays = overlays
        self.name = getattr(scene, "name", type(scene).__name__)

    def draw(self, canvas: Canvas, state: SceneState) -> None:
        self.scene.draw(canvas, state)
        for o in self.overlays:
            o.draw(canvas, state)
