"""The out-of-the-window view (SPEC §11, the paper's Fig. 11): the ADS-33 lateral reposition
course seen from the helicopter hovering at 35 ft.

World frame: x to the right along the course (m, the helicopter's y and the target's f_t
live on it), height above the ground, depth straight ahead. The eye is at (y, h, 0), looks
ahead pitched down by a fixed angle, and rolls with phi. The red poles stand at fixed course
positions; the white target circle at f_t and the smaller red helicopter circle at y stand in
the world at the same depth in front of the poles, so e_y is the gap between them. The
countdown sits high in the sky, clear of the poles and circles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes import overlay
from scenes.canvas import Canvas
from scenes.config import SceneConfig
from scenes.state import SceneState

FT = 0.3048

SKY_TOP = (38, 84, 156)
SKY_HORIZON = (190, 214, 236)
GROUND_NEAR = (74, 112, 52)
GROUND_FAR = (150, 168, 140)
GRID = (58, 90, 42)
POLE = (205, 28, 28)
POLE_DARK = (120, 14, 14)
TARGET = (255, 255, 255)
HELI = (230, 20, 20)
OUTLINE = (20, 20, 20)
COURSE_LINE = (214, 206, 170)
HILLS = (118, 140, 120)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: eye height, fixed pitch down, field of view across the width."""

    width: int
    height: int
    eye_height_m: float
    fov_deg: float
    pitch_down_deg: float

    def __post_init__(self) -> None:
        # constants of every projection, computed once (a frame projects ~10 times)
        th = math.radians(self.pitch_down_deg)
        object.__setattr__(self, "_cos_th", math.cos(th))
        object.__setattr__(self, "_sin_th", math.sin(th))
        f = 0.5 * self.width / math.tan(math.radians(self.fov_deg) / 2)
        object.__setattr__(self, "_focal", f)

    @property
    def focal_px(self) -> float:
        return self._focal

    def project(self, dx, height, depth, phi: float):
        """Screen (sx, sy) and camera depth of world points at lateral offset dx (m, from the
        eye), height above ground and depth ahead; floats or arrays (plain float arithmetic
        for single points: numpy's per-call cost was a fifth of a frame). Roll right
        (phi > 0) turns the world anticlockwise on the screen."""
        dx, height, depth = (
            v if isinstance(v, (float, int, np.ndarray)) else np.asarray(v, dtype=float)
            for v in (dx, height, depth)
        )
        dy = height - self.eye_height_m
        c, s = self._cos_th, self._sin_th
        y1 = dy * c + depth * s
        z1 = depth * c - dy * s
        cp, sp = math.cos(phi), math.sin(phi)
        xc = dx * cp - y1 * sp
        yc = dx * sp + y1 * cp
        f = self._focal
        zs = np.maximum(z1, 1e-6) if isinstance(z1, np.ndarray) else max(z1, 1e-6)
        return self.width / 2 + f * xc / zs, self.height / 2 - f * yc / zs, z1

    def lateral_reach(self, depth: float) -> float:
        """How far to either side of the eye (m) a point this deep ahead can be in view at
        any roll: the window's half-diagonal seen at that depth, with 25 % to spare (the
        pitch makes the camera depth differ a little from the depth ahead)."""
        return 1.25 * depth * math.hypot(self.width, self.height) / 2 / self.focal_px

    def horizon(self, phi: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """The horizon's point straight ahead and its unit direction on the screen."""
        th = math.radians(self.pitch_down_deg)
        f = self.focal_px
        t = math.tan(th)
        # Straight ahead at infinity y1/z1 = tan(th): xc/z1 = -tan(th) sin(phi), yc/z1 = ...
        hx = self.width / 2 + f * (-t * math.sin(phi))
        hy = self.height / 2 - f * (t * math.cos(phi))
        return (hx, hy), (math.cos(phi), -math.sin(phi))


@dataclass(frozen=True)
class Course:
    """Where the fixed objects stand (m)."""

    distance_m: float = 121.92
    pole_spacing_m: float = 50 * FT
    pole_depth_m: float = 60.0
    pole_height_m: float = 7.0
    end_pole_height_m: float = 10.0
    pole_width_m: float = 0.5
    circle_depth_m: float = 36.0
    circle_height_m: float = 3.5
    target_radius_m: float = 1.6
    heli_radius_m: float = 0.9
    margin_m: float = 90.0

    def pole_positions(self) -> np.ndarray:
        n0 = -int(self.margin_m // self.pole_spacing_m)
        n1 = int((self.distance_m + self.margin_m) // self.pole_spacing_m)
        return np.arange(n0, n1 + 1) * self.pole_spacing_m

    def is_end_pole(self, x: float) -> bool:
        return abs(x) < 1e-6 or abs(x - self.distance_m) < 1e-6


def _mix(a, b, w: float):
    return tuple(int(round(a[i] + (b[i] - a[i]) * w)) for i in range(3))


class OutsideScene:
    """Draws a ``SceneState`` as the out-of-the-window view."""

    name = "outside"
    SKY_BANDS = 12
    GROUND_DEPTHS = (12.0, 16.0, 21.0, 28.0, 38.0, 52.0, 75.0, 110.0, 170.0, 280.0, 500.0, 1000.0)
    HILL_DEPTH_M = 2500.0
    GRID_SPACING_M = 10.0
    GRID_HALF_SPAN_M = 160.0

    def __init__(self, cam: Camera, course: Course | None = None) -> None:
        self.cam = cam
        self.course = course or Course()
        self._poles = self.course.pole_positions()
        self._depths = np.array(self.GROUND_DEPTHS)
        k = self.SKY_BANDS
        self._sky_colors = [_mix(SKY_HORIZON, SKY_TOP, ((i + 0.5) / k) ** 0.9) for i in range(k)]
        dz = self.GROUND_DEPTHS
        self._ground_colors = []
        for j, z in enumerate(dz):  # far and hazy to near and rich, every other strip darker
            w = min(1.0, math.log(z / dz[0]) / math.log(dz[-1] / dz[0]))
            col = _mix(GROUND_NEAR, GROUND_FAR, w**0.8)
            self._ground_colors.append(_mix(col, (0, 0, 0), 0.06) if j % 2 else col)
        # bottom to top: the near ground below the nearest depth line, the ground strips
        # out to the horizon, the sky strips
        self._strip_colors = [GROUND_NEAR, *self._ground_colors, *self._sky_colors]
        rng = np.random.default_rng(35)  # fixed: the same hills in every run
        self._hill_x = np.arange(-6000.0, 6000.0 + 1, 150.0)
        base = 35 + 30 * np.sin(self._hill_x / 900.0) + 18 * np.sin(self._hill_x / 370.0 + 1.0)
        self._hill_h = np.maximum(8.0, base + rng.uniform(-8, 8, self._hill_x.size))
        self._hill_reach = cam.lateral_reach(self.HILL_DEPTH_M)

    @classmethod
    def from_config(cls, cfg: SceneConfig, width: int | None = None, height: int | None = None):
        d = cfg.display
        cam = Camera(
            width or d.width,
            height or d.height,
            d.eye_height_ft * FT,
            d.field_of_view_deg,
            d.camera_pitch_deg,
        )
        return cls(cam, Course(distance_m=cfg.target.distance_m))

    # geometry, also used by the tests ------------------------------------------------
    def circle_screen(self, x_world: float, state: SceneState, radius_m: float):
        """Screen centre and radius of a course circle standing at x_world."""
        c = self.course
        sx, sy, z = self.cam.project(
            x_world - state.y, c.circle_height_m, c.circle_depth_m, state.phi
        )
        return (float(sx), float(sy)), self.cam.focal_px * radius_m / float(z)

    def pole_quads(self, state: SceneState) -> list[tuple[float, list[tuple[float, float]]]]:
        """(x_world, corners) of every pole that is at least partly in view."""
        c = self.course
        xs = self._poles
        half = c.pole_width_m / 2
        hts = np.where(
            (np.abs(xs) < 1e-6) | (np.abs(xs - c.distance_m) < 1e-6),
            c.end_pole_height_m,
            c.pole_height_m,
        )
        dx = np.concatenate([xs - half, xs + half, xs + half, xs - half]) - state.y
        hh = np.concatenate([np.zeros_like(xs), np.zeros_like(xs), hts, hts])
        sx, sy, _ = self.cam.project(dx, hh, c.pole_depth_m, state.phi)
        sx = sx.reshape(4, -1)
        sy = sy.reshape(4, -1)
        W, H = self.cam.width, self.cam.height
        seen = (sx.max(0) >= 0) & (sx.min(0) <= W) & (sy.max(0) >= 0) & (sy.min(0) <= H)
        out = []
        for i in np.flatnonzero(seen).tolist():
            out.append((float(xs[i]), list(zip(sx[:, i].tolist(), sy[:, i].tolist()))))
        return out

    # drawing -----------------------------------------------------------------------
    def strip_edges(self, phi: float) -> tuple[tuple[float, float], tuple[float, float], list]:
        """The horizon point, the screen's up-normal of the horizon and the ascending offsets
        (px along that normal) where the ground and sky strips meet: near ground at the
        bottom (the strip edges are lines of constant depth, parallel to the horizon),
        the horizon at 0, then hazy to deep blue sky up to 0.75 of the height."""
        cam = self.cam
        h0, _d = cam.horizon(phi)
        n = (-math.sin(phi), -math.cos(phi))  # up, towards the sky
        gx, gy, _ = cam.project(0.0, 0.0, self._depths, phi)
        ground = ((gx - h0[0]) * n[0] + (gy - h0[1]) * n[1]).tolist()
        k = self.SKY_BANDS
        span = 0.75 * cam.height
        sky = [span * (i / k) ** 1.5 for i in range(1, k)]
        return h0, n, ground + [0.0] + sky

    def draw(self, canvas: Canvas, state: SceneState) -> None:
        if not (math.isfinite(state.phi) and math.isfinite(state.y)
                and math.isfinite(state.f_t)):
            canvas.fill((0, 0, 0))  # a diverged state has no picture: a blank screen, no crash
            return
        h0, n, edges = self.strip_edges(state.phi)
        canvas.strips(h0, n, edges, self._strip_colors)
        self._hills(canvas, state)
        self._grid(canvas, state)
        self._course_line(canvas, state)
        for _x, quad in self.pole_quads(state):
            canvas.polygon(POLE, quad)
            # a dark band near the top makes each pole read as an object, not a stripe
            top = [quad[3], quad[2]]
            mid = [_lerp(quad[2], quad[1], 0.18), _lerp(quad[3], quad[0], 0.18)]
            canvas.polygon(POLE_DARK, [top[0], top[1], mid[0], mid[1]])
        c = self.course
        ct, rt = self.circle_screen(state.f_t, state, c.target_radius_m)
        ch_, rh = self.circle_screen(state.y, state, c.heli_radius_m)
        canvas.circle(OUTLINE, ct, rt + 2.0)
        canvas.circle(TARGET, ct, rt)
        canvas.circle(OUTLINE, ch_, rh + 1.5)
        canvas.circle(HELI, ch_, rh)
        overlay.draw_countdown(canvas, state.countdown)

    def _hills(self, canvas: Canvas, state: SceneState) -> None:
        """Low hills far away (world-fixed, so they barely move): the horizon reads as
        land, not as the edge of a board."""
        xs = self._hill_x
        i0, i1 = np.searchsorted(xs, (state.y - self._hill_reach, state.y + self._hill_reach))
        i0, i1 = max(i0 - 1, 0), min(i1 + 1, xs.size)  # one beyond each edge of the view
        hx, hy = xs[i0:i1], self._hill_h[i0:i1]
        if hx.size < 2:
            return
        # only what stands above the horizon shows (the ground is drawn before the hills):
        # at eye height a point is on the horizon line, so that is the polygon's base
        eye = self.cam.eye_height_m
        hy = np.maximum(hy, eye)
        px, py, _ = self.cam.project(hx - state.y, hy, self.HILL_DEPTH_M, state.phi)
        bx, by, _ = self.cam.project(hx[[-1, 0]] - state.y, eye, self.HILL_DEPTH_M, state.phi)
        pts = list(zip(px.tolist(), py.tolist())) + list(zip(bx.tolist(), by.tolist()))
        canvas.polygon(HILLS, pts)

    def _grid(self, canvas: Canvas, state: SceneState) -> None:
        """Ground lines along the depth at every 10 m of the course: they converge on the
        horizon and slide sideways as the helicopter moves (the lateral speed cue)."""
        sp = self.GRID_SPACING_M
        x0 = math.floor((state.y - self.GRID_HALF_SPAN_M) / sp) * sp
        xs = x0 + sp * np.arange(int(2 * self.GRID_HALF_SPAN_M / sp) + 2)
        dx = xs - state.y
        near = 4.0
        far = 420.0
        ax, ay, _ = self.cam.project(dx, 0.0, near, state.phi)
        bx, by, _ = self.cam.project(dx, 0.0, far, state.phi)
        canvas.segments(GRID, np.column_stack([ax, ay]), np.column_stack([bx, by]))

    def _course_line(self, canvas: Canvas, state: SceneState) -> None:
        """A painted strip on the ground along the course, at the circles' depth."""
        c = self.course
        z0, z1 = c.circle_depth_m - 0.6, c.circle_depth_m + 0.6
        reach = self.cam.lateral_reach(z1)  # cut to the view: a shorter polygon fills faster
        xa = max(-c.margin_m, state.y - reach)
        xb = min(c.distance_m + c.margin_m, state.y + reach)
        if xb <= xa:
            return
        px, py, _ = self.cam.project(
            np.array([xa, xb, xb, xa]) - state.y, 0.0, np.array([z0, z0, z1, z1]), state.phi
        )
        canvas.polygon(COURSE_LINE, list(zip(px.tolist(), py.tolist())))


def _lerp(a, b, w: float):
    return (a[0] + (b[0] - a[0]) * w, a[1] + (b[1] - a[1]) * w)
