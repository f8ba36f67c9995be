"""The paper's Fig. 2: the course seen from behind, drawn flat. The white aircraft symbol
marks y and is rolled by phi; the white dot marks the target f_t; red poles stand at fixed
course positions."""

from __future__ import annotations

import math

from scenes import overlay
from scenes.canvas import Canvas
from scenes.config import SceneConfig
from scenes.outside import Course
from scenes.state import SceneState

SKY = (170, 200, 228)
SKY_TOP = (60, 104, 170)
GROUND = (86, 118, 64)
GROUND_LINE = (60, 84, 44)
POLE = (205, 28, 28)
POLE_TOP = (120, 14, 14)
TRACK = (235, 235, 235)
WHITE = (255, 255, 255)
DARK = (30, 30, 30)


def _mix(a, b, w: float):
    return tuple(int(round(a[i] + (b[i] - a[i]) * w)) for i in range(3))


class SchematicScene:
    """x along the course maps linearly onto the window; heights use the same scale."""

    name = "schematic"

    def __init__(self, width: int, height: int, course: Course | None = None) -> None:
        self.width, self.height = width, height
        self.course = course or Course()
        c = self.course
        self.x_lo = -0.18 * c.distance_m
        self.x_hi = 1.18 * c.distance_m
        self.scale = width / (self.x_hi - self.x_lo)  # px per m
        self.ground_y = height * 0.72
        self.fly_y = height * 0.45  # where the symbol and the target dot sit
        self.sym = height / 60.0  # px per symbol unit: the symbol is drawn large, not to scale

    @classmethod
    def from_config(cls, cfg: SceneConfig, width: int | None = None, height: int | None = None):
        return cls(
            width or cfg.display.width,
            height or cfg.display.height,
            Course(distance_m=cfg.target.distance_m),
        )

    def to_screen(self, x: float, height_m: float) -> tuple[float, float]:
        return (x - self.x_lo) * self.scale, self.ground_y - height_m * self.scale

    def aircraft_points(self, state: SceneState) -> dict[str, list[tuple[float, float]]]:
        """The symbol's parts (screen points), rolled by phi about its centre: right roll
        (phi > 0) dips the right rotor tip, i.e. turns the symbol clockwise on the screen."""
        cx, cy = self.to_screen(state.y, 0.0)[0], self.fly_y
        s = self.sym
        r = 7.0 * s  # rotor half span, m -> px
        parts = {
            "rotor": [(-r, -1.85 * s), (r, -1.85 * s), (r, -1.35 * s), (-r, -1.35 * s)],
            "body": [
                (-1.4 * s, -1.2 * s),
                (1.4 * s, -1.2 * s),
                (1.1 * s, 1.3 * s),
                (-1.1 * s, 1.3 * s),
            ],
            "mast": [
                (-0.25 * s, -1.4 * s),
                (0.25 * s, -1.4 * s),
                (0.25 * s, -1.1 * s),
                (-0.25 * s, -1.1 * s),
            ],
            "skid": [
                (-2.4 * s, 2.0 * s),
                (2.4 * s, 2.0 * s),
                (2.4 * s, 2.4 * s),
                (-2.4 * s, 2.4 * s),
            ],
        }
        c, sn = math.cos(state.phi), math.sin(state.phi)
        out = {}
        for k, pts in parts.items():
            # screen y is down: clockwise on screen is (x, y) -> (x c - y s, x s + y c)
            out[k] = [(cx + x * c - y * sn, cy + x * sn + y * c) for x, y in pts]
        return out

    def draw(self, canvas: Canvas, state: SceneState) -> None:
        w, h = self.width, self.height
        gy = self.ground_y
        bands = 6
        for i in range(bands):  # sky: light at the horizon, deeper above
            y0 = gy * i / bands
            canvas.rect(_mix(SKY_TOP, SKY, (i + 0.5) / bands), (0, y0, w, gy / bands + 1))
        canvas.rect(GROUND, (0, gy, w, h - gy))
        canvas.rect(GROUND_LINE, (0, gy, w, max(2, h * 0.006)))
        c = self.course
        for x in c.pole_positions():
            end = c.is_end_pole(x)
            x0, _ = self.to_screen(x, 0.0)
            ph = h * (0.16 if end else 0.11)
            pw = max(4.0, h * 0.012)
            canvas.rect(POLE, (x0 - pw / 2, gy - ph, pw, ph))
            canvas.rect(POLE_TOP, (x0 - pw / 2, gy - ph, pw, ph * 0.15))
            if end:
                label = "start" if abs(x) < 1e-6 else "400 ft"
                canvas.text(label, (x0, gy + h * 0.04), max(12, int(h * 0.035)), WHITE)
        tx = self.to_screen(state.f_t, 0.0)[0]
        ty = self.fly_y
        r = max(4.0, h * 0.018)
        canvas.line(TRACK, (tx, ty + 2.6 * self.sym), (tx, gy), 1)
        parts = self.aircraft_points(state)
        for part in ("rotor", "mast", "body", "skid"):
            pts = parts[part]
            canvas.polygon(WHITE, pts)
            for i in range(len(pts)):  # anti-aliased rims: the rolled symbol stays crisp
                canvas.line(WHITE, pts[i], pts[(i + 1) % len(pts)], smooth=True)
        canvas.circle(DARK, (tx, ty), r + 2)  # the target on top: visible when aligned
        canvas.circle(WHITE, (tx, ty), r)
        canvas.text(
            f"e_y {state.e_y:+6.2f} m",
            (w * 0.02, h * 0.95),
            max(12, int(h * 0.04)),
            WHITE,
            anchor="midleft",
        )
        overlay.draw_countdown(canvas, state.countdown)
