"""The bridge's last resort (docs/MOTION.md, "When the bridge itself fails").

When the bridge's own loop raises — a bug in the core, the validator or the log writer, a
platform whose feedback fails — the platform must still be brought back: every tick, from the
last pose it was sent, to neutral, within the configured limits. This module plans that fade.
It shares no code with the limiter and the state machine in ``bridge_core`` on purpose: what
just failed must not be what brings the person on the platform back. Plain floats and the
standard library only.

Per axis the plan is two polynomial pieces in time whose extremes are found in closed form, so
every value sampled from them is within the limits, and every change over a tick (the mean of
a derivative) too:

1. a stop: the velocity a cubic from (v0, a0) to rest, v(t) = (T - t)^2 (alpha + beta t); the
   shortest T on a geometric grid whose jerk (linear: extreme at the ends), acceleration
   (extreme at its vertex), velocity (extreme where a = 0) and position (extreme where v = 0)
   are within the limits;
2. rest to rest to neutral: the quintic D (10 x^3 - 15 x^4 + 6 x^5), T from its peaks
   1.875 D/T, 5.774 D/T^2 and 60 D/T^3.

If no stop fits — the axis heads for a position limit at speed — it brakes as the limiter's
safety filter certified it could (the acceleration falling by J dt a tick against the motion)
and plans again the next tick.
"""

from __future__ import annotations

import math

#: Plans keep this much below each limit, so that rounding in the samples cannot exceed it.
_MARGIN = 1e-9
#: Stop durations tried: from a lower bound up by this factor, at most up to _T_MAX.
_GROWTH = 1.1
_T_MAX = 120.0


class AxisFade:
    """One axis: ``sample()`` once a tick gives (p, v, a) for that tick; ``done`` after the
    tick that reached (0, 0, 0) exactly."""

    def __init__(self, p: float, v: float, a: float, position: float, velocity: float,
                 acceleration: float, jerk: float, dt: float) -> None:
        self.dt = dt
        # never refuse every plan because the start itself is already beyond a limit
        self.pos, self.vel, self.acc, self.jerk = position, velocity, acceleration, jerk
        self.state = (p, v, a)
        self.plan: tuple | None = None  # (t into the plan, stop, move)
        self.done = p == 0.0 and v == 0.0 and a == 0.0
        self.braked = 0  # ticks spent braking before a plan fitted

    def sample(self) -> tuple[float, float, float]:
        if self.done:
            return 0.0, 0.0, 0.0
        if self.plan is None:
            self.plan = self._make_plan(*self.state)
            if self.plan is None:
                self.braked += 1
                self.state = self._brake(*self.state)
                return self.state
        t, stop, move = self.plan
        t += self.dt
        self.plan = (t, stop, move)
        t_stop = stop[-1]
        if t <= t_stop:
            out = _stop_at(stop, t)
        elif t < t_stop + move[1]:
            out = _move_at(move, t - t_stop)
        else:
            out = (0.0, 0.0, 0.0)
            self.done = True
        self.state = out
        return out

    def _brake(self, p: float, v: float, a: float) -> tuple[float, float, float]:
        """One tick of the hardest brake against the motion (or against the acceleration), the
        brake the limiter's safety filter certified; but where that would reverse the motion
        within this tick, the tick ends at rest instead if that keeps within the position
        limit (a reversal is what carried an axis moving slowly away from a limit over it)."""
        dt = self.dt
        c = self.jerk * dt
        stop = -v / dt  # the acceleration that ends this tick at rest
        at_rest_ok = abs(p + 0.5 * v * dt) <= self.pos
        if self._up(p, v, a):
            a1 = max(a - c, -self.acc)
            if v + a1 * dt < 0.0 and a1 <= stop <= a + c and at_rest_ok:
                a1 = stop
        else:
            a1 = min(a + c, self.acc)
            if v + a1 * dt > 0.0 and a - c <= stop <= a1 and at_rest_ok:
                a1 = stop
        v1 = v + a1 * dt
        return p + 0.5 * (v + v1) * dt, v1, a1

    def _up(self, p: float, v: float, a: float) -> bool:
        """Which way to brake against: True for up. The velocity once the acceleration is
        ramped to 0 at the jerk limit (``ahead``) says where the axis ends up going; where it
        differs in sign from the velocity now, the axis first goes on the way it moves (about
        v^2 / 2|a|), then reverses and goes the other way (about its stop from ``ahead``).
        The brake acts against whichever of the two leaves less room before its position
        limit: moving slowly down while accelerating hard up, that is the way up (braking
        against the velocity pushed it over the upper limit); moving up fast while braking
        hard, 3 mm below the upper limit, it is the way up too (braking against ``ahead`` let
        it cross by 0.9 mrad)."""
        ahead = v + a * abs(a) / (2.0 * self.jerk)
        if v == 0.0 or ahead == 0.0 or (v > 0.0) == (ahead > 0.0):
            way = ahead if ahead != 0.0 else (v if v != 0.0 else a)
            return way > 0.0
        now = v * v / (2.0 * max(abs(a), 1e-12))  # on the way it moves, until it reverses
        w = abs(ahead)  # then the other way: a jerk-limited stop from w
        later = w * w / (2.0 * self.acc) + w * self.acc / (2.0 * self.jerk)
        room_now = self.pos - (p if v > 0.0 else -p) - now
        room_later = self.pos - (p if ahead > 0.0 else -p) - later
        return (v > 0.0) if room_now <= room_later else (ahead > 0.0)

    def _make_plan(self, p: float, v: float, a: float) -> tuple | None:
        # beyond a limit already (a broken core, or a brake from a state the limiter never
        # certified): plan from where the axis is, never further, so the fade always ends
        self.pos = max(self.pos, abs(p))
        self.vel = max(self.vel, abs(v))
        self.acc = max(self.acc, abs(a))
        stop = self._fit_stop(p, v, a)
        if stop is None:
            return None
        p_s = _stop_at(stop, stop[-1])[0] if stop[-1] > 0.0 else p
        d = abs(p_s)
        if d == 0.0:
            t_move = 0.0
        else:
            vm, am, jm = (x * (1.0 - _MARGIN) for x in (self.vel, self.acc, self.jerk))
            t_move = max(1.875 * d / vm, math.sqrt(5.7735026918962584 * d / am),
                         (60.0 * d / jm) ** (1.0 / 3.0))
        return 0.0, stop, (p_s, t_move)

    def _fit_stop(self, p: float, v: float, a: float) -> tuple | None:
        if v == 0.0 and a == 0.0:
            return (p, 0.0, 0.0, 0.0, 0.0, 0.0)
        jm = self.jerk * (1.0 - _MARGIN)
        # jerk at the ends |6 v + 4 a T| / T^2 and |6 v + 2 a T| / T^2 need at least this
        t = max(self.dt, math.sqrt(abs(v) / jm), abs(a) / jm)
        while t <= _T_MAX:
            stop = _stop_coeffs(p, v, a, t)
            if self._stop_fits(stop):
                return stop
            t *= _GROWTH
        return None

    def _stop_fits(self, stop: tuple) -> bool:
        """Every extreme of the stop within the limits less the margin; but the start position
        (t = 0, already sent) may be anywhere up to its limit: from within the margin of a
        position limit every stop was refused, and the brake that took over crossed it."""
        p, v, a, c2, c3, t_end = stop
        keep = 1.0 - _MARGIN
        if max(abs(2.0 * c2), abs(2.0 * c2 + 6.0 * c3 * t_end)) > self.jerk * keep:
            return False
        ts = [0.0, t_end]
        if c3 != 0.0:
            tv = -c2 / (3.0 * c3)  # the acceleration's vertex
            if 0.0 < tv < t_end:
                ts.append(tv)
        if max(abs(_stop_at(stop, x)[2]) for x in ts) > self.acc * keep:
            return False
        ts = [0.0, t_end, *_roots_in(3.0 * c3, 2.0 * c2, a, t_end)]  # a(t) = 0
        if max(abs(_stop_at(stop, x)[1]) for x in ts) > self.vel * keep:
            return False
        ts = [0.0, t_end]
        den = a * t_end + 2.0 * v  # v(t) = 0 at T (twice) and at -v T / (a T + 2 v)
        if den != 0.0:
            tr = -v * t_end / den
            if 0.0 < tr < t_end:
                ts.append(tr)
        return max(abs(_stop_at(stop, x)[0]) for x in ts) <= max(self.pos * keep, abs(p))


def _stop_coeffs(p: float, v: float, a: float, t_end: float) -> tuple:
    """v(t) = v + a t + c2 t^2 + c3 t^3 with v(T) = 0 and a(T) = 0."""
    c2 = (-3.0 * v - 2.0 * a * t_end) / (t_end * t_end)
    c3 = (2.0 * v + a * t_end) / (t_end * t_end * t_end)
    return p, v, a, c2, c3, t_end


def _stop_at(stop: tuple, t: float) -> tuple[float, float, float]:
    p, v, a, c2, c3, _ = stop
    return (
        p + t * (v + t * (0.5 * a + t * (c2 / 3.0 + t * c3 / 4.0))),
        v + t * (a + t * (c2 + t * c3)),
        a + t * (2.0 * c2 + t * 3.0 * c3),
    )


def _move_at(move: tuple, t: float) -> tuple[float, float, float]:
    """The rest-to-rest quintic from p_s (at t = 0) to 0 (at t = T)."""
    p_s, t_end = move
    x = t / t_end
    s = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
    ds = 30.0 * x * x * (1.0 - x) * (1.0 - x) / t_end
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (t_end * t_end)
    return p_s * (1.0 - s), -p_s * ds, -p_s * dds


def _roots_in(q2: float, q1: float, q0: float, t_end: float) -> list[float]:
    """Real roots of q2 t^2 + q1 t + q0 inside (0, t_end)."""
    if q2 == 0.0:
        roots = [-q0 / q1] if q1 != 0.0 else []
    else:
        disc = q1 * q1 - 4.0 * q2 * q0
        if disc < 0.0:
            return []
        r = math.sqrt(disc)
        roots = [(-q1 - r) / (2.0 * q2), (-q1 + r) / (2.0 * q2)]
    return [x for x in roots if 0.0 < x < t_end]


class LastResortFade:
    """Both axes from the last pose commanded: ``next()`` once a tick gives {axis: (p, v, a)}
    for that tick; ``done`` once every axis is exactly at neutral (that tick was sent)."""

    def __init__(self, start: dict[str, tuple[float, float, float]],
                 limits: dict[str, tuple[float, float, float, float]], dt: float) -> None:
        self.axes = {name: AxisFade(*start[name], *limits[name], dt) for name in start}

    @property
    def done(self) -> bool:
        return all(ax.done for ax in self.axes.values())

    def next(self) -> dict[str, tuple[float, float, float]]:
        return {name: ax.sample() for name, ax in self.axes.items()}


__all__ = ["AxisFade", "LastResortFade"]
