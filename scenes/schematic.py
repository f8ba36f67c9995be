"""The paper's Fig. 2: the course seen from behind, drawn flat. The white aircraft symbol
marks y and is rolled by phi; the white dot marks the target f_t; red poles stand at fixed
course positions."""

from __future__ import annotations

import math

from app.config import Config
from scenes import overlay
from scenes.canvas import Canvas
from scenes.outside import Course
from scenes.state import SceneState

SKY = (120, 160, 210)
GROUND = (96, 128, 72)
POLE = (205, 28, 28)
WHITE = (255, 255, 255)
DARK = (30, 30, 30)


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
        self.heli_height_m = 35 * 0.3048

    @classmethod
    def from_config(cls, cfg: Config, width: int | None = None, height: int | None = None):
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
        cx, cy = self.to_screen(state.y, self.heli_height_m)
        s = self.scale
        r = 7.0 * s  # rotor half span, m -> px
        parts = {
            "rotor": [(-r, -1.6 * s), (r, -1.6 * s)],
            "body": [
                (-1.4 * s, -1.2 * s),
                (1.4 * s, -1.2 * s),
                (1.1 * s, 1.3 * s),
                (-1.1 * s, 1.3 * s),
            ],
            "skid": [(-2.2 * s, 2.2 * s), (2.2 * s, 2.2 * s)],
        }
        c, sn = math.cos(state.phi), math.sin(state.phi)
        out = {}
        for k, pts in parts.items():
            # screen y is down: clockwise on screen is (x, y) -> (x c - y s, x s + y c)
            out[k] = [(cx + x * c - y * sn, cy + x * sn + y * c) for x, y in pts]
        return out

    def draw(self, canvas: Canvas, state: SceneState) -> None:
        w, h = self.width, self.height
        canvas.fill(SKY)
        canvas.rect(GROUND, (0, self.ground_y, w, h - self.ground_y))
        c = self.course
        for x in c.pole_positions():
            ht = c.end_pole_height_m if c.is_end_pole(x) else c.pole_height_m
            x0, y0 = self.to_screen(x, 0.0)
            _, y1 = self.to_screen(x, ht)
            pw = max(3.0, c.pole_width_m * self.scale * 2)
            canvas.rect(POLE, (x0 - pw / 2, y1, pw, y0 - y1))
        tx, ty = self.to_screen(state.f_t, self.heli_height_m)
        canvas.circle(DARK, (tx, ty), 0.9 * self.scale + 2)
        canvas.circle(WHITE, (tx, ty), 0.9 * self.scale)
        parts = self.aircraft_points(state)
        canvas.line(WHITE, *parts["rotor"], width=max(2, int(0.35 * self.scale)))
        canvas.polygon(WHITE, parts["body"])
        canvas.line(WHITE, *parts["skid"], width=max(2, int(0.25 * self.scale)))
        canvas.text(
            f"e_y {state.e_y:+6.2f} m",
            (w * 0.02, h * 0.95),
            max(12, int(h * 0.04)),
            WHITE,
            anchor="midleft",
        )
        overlay.draw_countdown(canvas, state.countdown)
