"""The bridge's safety logic as pure functions of time: the second-order limiter, the outer
monitor and the state machine. No sockets, no clock: ``BridgeCore.step`` takes the tick's time
and what arrived, so tests drive it with a simulated clock.

States (docs/MOTION.md)::

    PARKED --N valid "run" or "ready"--> ENGAGING --converged--> TRACKING
    ENGAGING/TRACKING --stale | end | hold | invalid burst | stop--> FADING --neutral--> PARKED
    any --outer monitor trips--> FAULT (latched; driven to neutral; reset at neutral -> PARKED)

The limiter always runs, in every state: the pose sent to the platform is integrated from an
acceleration bounded by the limits whose change per tick is bounded by the jerk limit, so it is
continuous in position and velocity (and its acceleration changes only within the jerk limit)
through every transition, and every transition only changes the limiter's target.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from io_devices.motion_protocol import TRACKED, Message, Rejected

PARKED, ENGAGING, TRACKING, FADING, FAULT = "PARKED", "ENGAGING", "TRACKING", "FADING", "FAULT"
STATES = (PARKED, ENGAGING, TRACKING, FADING, FAULT)
STATE_CODE = {s: i for i, s in enumerate(STATES)}
AXES = ("roll", "lateral")


@dataclass(frozen=True)
class Limits:
    """Per-axis position, velocity, acceleration and jerk bounds (rad or m based); without a
    jerk bound (inf) the limiter is second order (acceleration steps are allowed)."""

    position: float
    velocity: float
    acceleration: float
    jerk: float = math.inf


@dataclass(frozen=True)
class Monitor:
    position: float
    velocity: float
    acceleration: float
    following_error: float
    jerk: float = math.inf


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


#: Gain (1/s) of the linear zone near the target; with the braking curve at half the
#: acceleration limit the linear zone needs at most K^2 |e| <= a_max there.
LINEAR_GAIN = 20.0


def limit_step(
    p: float,
    v: float,
    target: float,
    target_vel: float,
    lim: Limits,
    vel_cap: float,
    dt: float,
    a_prev: float = 0.0,
    target_acc: float = 0.0,
) -> tuple[float, float, float]:
    """One step of the limiter: (p, v) -> (p', v', a) towards ``target``; ``a_prev`` is the
    acceleration of the step before (it matters only with a jerk limit).

    Without a jerk limit (second order): the wanted velocity is the target's plus a
    braking-curve term, sign(e) min(sqrt(2 a_b |e|), K |e|) with a_b = a_max / 2, so the axis
    can always stop at the target; it is bounded by ``vel_cap`` (<= the velocity limit) and by
    the braking distance to either position limit. The acceleration that reaches it within one
    step is clamped to +-a_max, and the step integrates it exactly (p' = p + (v + v') dt / 2),
    so |v' - v| <= a_max dt always. With a jerk limit see ``_limit_step_jerk``.
    """
    if lim.jerk < math.inf:
        return _limit_step_jerk(p, v, a_prev, target, target_vel, target_acc, lim, vel_cap, dt)
    a_max = lim.acceleration
    a_b = 0.5 * a_max
    k_lin = min(LINEAR_GAIN, 0.2 / dt)  # K dt <= 0.2: the linear zone never overshoots
    e = target - p
    ae = abs(e)
    mag = min(math.sqrt(2.0 * a_b * ae), k_lin * ae)
    v_des = target_vel + (mag if e >= 0.0 else -mag)
    room_hi = max(lim.position - p, 0.0)
    room_lo = max(lim.position + p, 0.0)
    v_des = _clamp(
        v_des,
        -min(math.sqrt(2.0 * a_b * room_lo), k_lin * room_lo),
        min(math.sqrt(2.0 * a_b * room_hi), k_lin * room_hi),
    )
    cap = min(vel_cap, lim.velocity)
    v_des = _clamp(v_des, -cap, cap)
    a = _clamp((v_des - v) / dt, -a_max, a_max)
    v1 = v + a * dt
    p1 = p + 0.5 * (v + v1) * dt
    return p1, v1, a


def _wanted_speed(e: float, a_b: float, j_b: float, k_lin: float) -> tuple[float, float]:
    """The speed from which a stop with acceleration a_b and jerk j_b (acceleration ramped up
    and back to 0) covers the distance ``e`` >= 0, capped by the linear zone K e near the end;
    and its slope d/de (the feedforward that lets the velocity loop follow the curve)."""
    if e <= 0.0:
        return 0.0, k_lin
    h = a_b * a_b / (2.0 * j_b)
    if e >= a_b * a_b * a_b / (j_b * j_b):  # reaches a_b: e = w^2 / (2 a_b) + w a_b / (2 j_b)
        w = math.sqrt(h * h + 2.0 * a_b * e) - h
        dw = a_b / (w + h)
    else:  # a triangle of acceleration: e = w sqrt(w / j_b)
        w = (j_b * e * e) ** (1.0 / 3.0)
        dw = 2.0 * w / (3.0 * e)
    if k_lin * e < w:
        return k_lin * e, k_lin
    return w, dw


def stop_ahead(v: float, a: float, a_max: float, jerk: float) -> float:
    """How far ahead (>= 0) the axis still goes under the hardest brake, a(t) = max(a - J t,
    -a_max), from velocity ``v`` and acceleration ``a``: the largest displacement before the
    velocity turns negative. The limiter's stepped brake (a falls by J dt per tick) never goes
    further: its acceleration is below this ramp at every instant."""
    disc = a * a + 2.0 * jerk * v
    if disc < 0.0:  # the velocity never becomes positive
        return 0.0
    t = (a + math.sqrt(disc)) / jerk  # v(t) = 0 on the ramp
    t1 = (a + a_max) / jerk  # the ramp reaches -a_max
    if t <= t1:
        x = v * t + 0.5 * a * t * t - jerk * t * t * t / 6.0
    else:
        v1 = v + a * t1 - 0.5 * jerk * t1 * t1
        x = v * t1 + 0.5 * a * t1 * t1 - jerk * t1 * t1 * t1 / 6.0 + v1 * v1 / (2.0 * a_max)
    return max(x, 0.0)


#: Steps of the discrete brake simulated at most (a stop from any speed within the limits
#: takes far fewer at 2 kHz); beyond it the state counts as unsafe.
_MAX_BRAKE_STEPS = 100_000


def _safe_ahead(p: float, v: float, a: float, pos: float, vel: float, a_max: float,
                jerk: float, dt: float) -> bool:
    """The limiter's own brake from (p, v, a) — the acceleration falling by J dt a tick to
    -a_max — stays below +pos, and its velocity below +vel, at every step.

    The continuous ramp (``stop_ahead``, velocity peak v + a^2 / 2J) bounds it from above and
    answers almost every tick; only when that bound fails is the brake stepped exactly, with
    the same arithmetic as the limiter's step. The brake from the next state is then exactly
    the rest of this one, which is what makes braking keep the state safe tick after tick."""
    if p + stop_ahead(v, a, a_max, jerk) <= pos and v + max(a, 0.0) ** 2 / (2 * jerk) <= vel:
        return True
    if not (p <= pos and v <= vel):
        return False
    c = jerk * dt
    for _ in range(_MAX_BRAKE_STEPS):
        if v <= 0.0 and a <= 0.0:  # from here on the axis only moves back
            return True
        a = max(a - c, -a_max)
        v1 = v + a * dt
        p = p + 0.5 * (v + v1) * dt
        v = v1
        if not (p <= pos and v <= vel):
            return False
    return False


def _limit_step_jerk(
    p: float,
    v: float,
    a0: float,
    target: float,
    target_vel: float,
    target_acc: float,
    lim: Limits,
    vel_cap: float,
    dt: float,
) -> tuple[float, float, float]:
    """One step of the third-order limiter: the acceleration changes by at most J dt a tick.

    Nominal: a wanted velocity from the braking curve of a jerk-limited stop (a_b = a_max/2,
    j_b = J/2) towards the target and away from both position limits, capped by ``vel_cap``;
    an acceleration that lands on it without overshoot (a^2 / (2 j_v) + a dt = |dv|, j_v = J/2)
    plus the curve's and the target's acceleration as feedforward; clamped to a0 +- J dt, then
    to +-a_max. Safety filter: the step is taken only if the limiter's own brake from the state
    it leads to (``_safe_ahead``) stays within +-position and +-vel_cap; otherwise the nearest
    acceleration that passes is taken — at worst that brake (a0 -+ J dt), whose continuation
    is the brake checked a tick earlier. So by induction |p| <= position and |v| <= vel_cap at
    every tick (the config rule J >= a_max^2 / vel_cap keeps one side's brake from breaking
    the other's limits).
    """
    a_max, jerk, pos = lim.acceleration, lim.jerk, lim.position
    a_b, j_b, j_v = 0.5 * a_max, 0.5 * jerk, 0.5 * jerk
    k_lin = min(LINEAR_GAIN, 0.2 / dt)
    cap = min(vel_cap, lim.velocity)
    e = target - p
    w, dw = _wanted_speed(abs(e), a_b, j_b, k_lin)
    v_des = target_vel + (w if e >= 0.0 else -w)
    ff = dw * (target_vel - v) + target_acc  # d v_des / dt along the curve
    hi, dhi = _wanted_speed(max(pos - p, 0.0), a_b, j_b, k_lin)
    lo, dlo = _wanted_speed(max(pos + p, 0.0), a_b, j_b, k_lin)
    if v_des > hi:
        v_des, ff = hi, -dhi * v
    elif v_des < -lo:
        v_des, ff = -lo, -dlo * v
    if v_des > cap:
        v_des, ff = cap, 0.0
    elif v_des < -cap:
        v_des, ff = -cap, 0.0
    ev = v_des - v
    m = j_v * (math.sqrt(dt * dt + 2.0 * abs(ev) / j_v) - dt)
    c = jerk * dt
    lo_a, hi_a = max(a0 - c, -a_max), min(a0 + c, a_max)
    if lo_a > hi_a:  # a0 beyond +-a_max (a corrupted state): the acceleration limit wins
        lo_a = hi_a = _clamp(a0, -a_max, a_max)
    a1 = _clamp(ff + (m if ev >= 0.0 else -m), lo_a, hi_a)

    def up_ok(x: float) -> bool:
        v1 = v + x * dt
        return _safe_ahead(p + 0.5 * (v + v1) * dt, v1, x, pos, cap, a_max, jerk, dt)

    def lo_ok(x: float) -> bool:
        v1 = v + x * dt
        return _safe_ahead(-(p + 0.5 * (v + v1) * dt), -v1, -x, pos, cap, a_max, jerk, dt)

    # each side's safety is monotone in the acceleration (more of it: a higher state and a
    # higher brake from it), so the safe ones form an interval; take the one nearest the
    # nominal. The brakes (lo_a, hi_a) are safe for their own side by induction.
    if not up_ok(a1):
        a1 = _edge(up_ok, lo_a, a1) if up_ok(lo_a) else lo_a
    elif not lo_ok(a1):
        a1 = _edge(lo_ok, hi_a, a1) if lo_ok(hi_a) else hi_a
    v1 = v + a1 * dt
    return p + 0.5 * (v + v1) * dt, v1, a1


def _edge(ok, good: float, bad: float, steps: int = 30) -> float:
    """The value nearest ``bad`` on the ``good`` side of where the monotone ``ok`` flips."""
    for _ in range(steps):
        mid = 0.5 * (good + bad)
        if ok(mid):
            good = mid
        else:
            bad = mid
    return good


@dataclass
class Axis:
    """The limited pose of one axis as sent to the platform (``j``: the last step's jerk)."""

    p: float = 0.0
    v: float = 0.0
    a: float = 0.0
    j: float = 0.0


@dataclass
class TickOut:
    """What one bridge tick decided (the log line and the platform command)."""

    t: float
    state: str
    roll: float
    roll_rate: float
    roll_acc: float
    lateral: float
    lateral_vel: float
    lateral_acc: float
    roll_cmd: float
    lateral_cmd: float
    msg_roll: float | None
    msg_lateral: float | None
    msg_t: float | None
    seq: int | None
    changed: str | None = None  # "OLD->NEW: reason" when the state changed this tick
    #: how old the cue the command is built from is at this tick (s): from the message's
    #: stamp when the clocks are shared (``stamp_origin_ns``), else since its arrival
    msg_age: float | None = None


@dataclass
class CoreSettings:
    """The part of the bridge config the pure logic needs (times in s)."""

    dt: float
    roll: Limits
    lateral: Limits
    roll_monitor: Monitor
    lateral_monitor: Monitor
    engage_messages: int = 10
    stale_s: float = 0.1
    invalid_limit: int = 10
    invalid_window_s: float = 1.0
    engage_velocity_fraction: float = 0.5
    extrapolate_s: float = 0.02
    engaged_position_tol: float = 0.002
    engaged_velocity_tol: float = 0.02
    parked_position_tol: float = 0.0005
    parked_velocity_tol: float = 0.005

    @classmethod
    def from_config(cls, b) -> CoreSettings:
        """From ``cfg.bridge`` (io_devices.config.Bridge)."""

        def lim(x) -> Limits:
            return Limits(x.position, x.velocity, x.acceleration, x.jerk)

        def mon(x) -> Monitor:
            return Monitor(x.position, x.velocity, x.acceleration, x.following_error, x.jerk)

        return cls(
            dt=1.0 / b.rate_hz,
            roll=lim(b.roll),
            lateral=lim(b.lateral),
            roll_monitor=mon(b.monitor.roll),
            lateral_monitor=mon(b.monitor.lateral),
            engage_messages=b.engage_messages,
            stale_s=b.stale_ms / 1000.0,
            invalid_limit=b.invalid_limit,
            invalid_window_s=b.invalid_window_s,
            engage_velocity_fraction=b.engage_velocity_fraction,
            extrapolate_s=b.extrapolate_ms / 1000.0,
            engaged_position_tol=b.engaged_position_tol,
            engaged_velocity_tol=b.engaged_velocity_tol,
            parked_position_tol=b.parked_position_tol,
            parked_velocity_tol=b.parked_velocity_tol,
        )


@dataclass
class BridgeCore:
    """The state machine over the limiter. ``step`` once per bridge tick."""

    s: CoreSettings
    state: str = PARKED
    axes: dict[str, Axis] = field(default_factory=lambda: {a: Axis() for a in AXES})
    consecutive_run: int = 0
    last_valid_t: float = -math.inf
    last_run: Message | None = None
    last_run_t: float = -math.inf
    #: the roll acceleration between the last two run messages (the message has none)
    last_run_roll_acc: float = 0.0
    stop_requested: bool = False
    fault_reason: str = ""
    reason: str = "start"
    measured: dict[str, float] | None = None
    #: CLOCK_MONOTONIC ns at bridge time 0, when the simulator shares the bridge's clock (one
    #: host): the cue is then extrapolated by its real age, now - stamp_ns, which includes the
    #: transport and the phase of the bridge's tick against the simulator's; None (another
    #: host, or a test without stamps): by the time since its arrival
    stamp_origin_ns: int | None = None
    _rejects: deque = field(default_factory=deque)

    # --- operator and process events
    def request_stop(self) -> None:
        """SIGINT/SIGTERM: fade to neutral; the process exits once PARKED (``done``)."""
        self.stop_requested = True

    @property
    def done(self) -> bool:
        """Stop requested and the platform parked (or, in FAULT, at neutral)."""
        if not self.stop_requested:
            return False
        return self.state == PARKED or (self.state == FAULT and self.at_neutral())

    def at_neutral(self) -> bool:
        s = self.s
        return all(
            abs(ax.p) <= s.parked_position_tol and abs(ax.v) <= s.parked_velocity_tol
            for ax in self.axes.values()
        )

    def reset(self) -> tuple[bool, str]:
        """The operator's reset of a latched FAULT: only once the platform is at neutral."""
        if self.state != FAULT:
            return False, f"not in FAULT (state {self.state})"
        if not self.at_neutral():
            return False, "platform not at neutral yet"
        trip = self._monitor(self.measured)
        if trip:
            return False, f"still tripped: {trip}"
        self._go(PARKED, "operator reset")
        self.fault_reason = ""
        return True, "reset: PARKED"

    def fault(self, reason: str) -> None:
        if self.state != FAULT:
            self.fault_reason = reason
            self._go(FAULT, reason)

    # --- one tick
    def step(
        self,
        t: float,
        results: list[Message | Rejected] = (),  # type: ignore[assignment]
        feedback: dict[str, float] | None = None,
    ) -> TickOut:
        """Advance to bridge time ``t`` with the validated input of this tick (in arrival
        order) and the platform's measured pose from the last tick (or None)."""
        s = self.s
        self._changed: str | None = None
        end = hold = False
        for r in results:
            if isinstance(r, Rejected):
                self._rejects.append(t)
                self.consecutive_run = 0
                continue
            if t - self.last_valid_t > s.stale_s:
                # a silence breaks the run of messages: N in a row means N from one live
                # stream, not 9 from a simulator that died and 1 from its successor
                self.consecutive_run = 0
            self.last_valid_t = t
            if r.mode in TRACKED:  # a run's cue, or the next run's start pose at rest
                self.consecutive_run += 1
                prev = self.last_run
                gap = r.t - prev.t if prev is not None else 0.0
                self.last_run_roll_acc = (
                    (r.roll_rate - prev.roll_rate) / gap
                    if prev is not None and 0.0 < gap <= s.stale_s else 0.0
                )
                self.last_run = r
                self.last_run_t = t
            else:
                self.consecutive_run = 0
                end = end or r.mode == "end"
                hold = hold or r.mode == "hold"
        while self._rejects and self._rejects[0] <= t - s.invalid_window_s:
            self._rejects.popleft()
        stale = t - self.last_valid_t > s.stale_s
        burst = len(self._rejects) >= s.invalid_limit

        st = self.state
        if st == PARKED:
            if (
                not self.stop_requested
                and not stale
                and not burst
                and self.consecutive_run >= s.engage_messages
            ):
                self._go(ENGAGING, f"{self.consecutive_run} valid run messages")
        elif st in (ENGAGING, TRACKING):
            why = (
                "stop requested" if self.stop_requested
                else "stale stream" if stale
                else "end of stream" if end
                else "simulator holds" if hold
                else "repeated invalid input" if burst
                else ""
            )
            if why:
                self._go(FADING, why)
        elif st == FADING:
            if self.at_neutral():
                self._go(PARKED, "at neutral")

        engaged = self.state in (ENGAGING, TRACKING)
        m = self.last_run
        held = False
        age = None
        if m is not None:
            age = (t - (m.stamp_ns - self.stamp_origin_ns) * 1e-9
                   if self.stamp_origin_ns is not None else t - self.last_run_t)
        if engaged and m is not None:
            since = max(age, 0.0)
            ahead = min(since, s.extrapolate_s)
            # beyond the horizon the command holds that pose, at rest: a target that kept its
            # rate (or acceleration) while its pose stood still would drag the platform past it
            held = since > s.extrapolate_s
            goal = {
                "roll": (m.roll, m.roll_rate, self.last_run_roll_acc),
                "lateral": (m.lateral, m.lateral_vel, m.lateral_acc),
            }
        else:
            ahead = 0.0
            goal = {"roll": (0.0, 0.0, 0.0), "lateral": (0.0, 0.0, 0.0)}
        frac = s.engage_velocity_fraction if self.state == ENGAGING else 1.0
        cmd = {}
        cmd_v = {}
        for name in AXES:
            lim: Limits = getattr(s, name)
            g, gv, ga = goal[name]
            # the command's acceleration and rate are clamped first, then extrapolated over
            # the message gap, then clamped again with the pose: a wild (but plausible) rate
            # cannot push the target
            ga = _clamp(ga, -lim.acceleration, lim.acceleration)
            gv = _clamp(gv, -lim.velocity, lim.velocity)
            g = _clamp(g + (gv + 0.5 * ga * ahead) * ahead, -lim.position, lim.position)
            gv = _clamp(gv + ga * ahead, -lim.velocity, lim.velocity)
            if held:
                gv = ga = 0.0
            cmd[name] = g
            cmd_v[name] = gv
            # the step moves the axis from where it was a tick ago to now: the limiter
            # compares that start with the command's pose at the same instant (t - dt), so
            # it lands on the command at t instead of a tick ahead of it
            g0 = _clamp(g - (gv - 0.5 * ga * s.dt) * s.dt, -lim.position, lim.position)
            gv0 = _clamp(gv - ga * s.dt, -lim.velocity, lim.velocity)
            ax = self.axes[name]
            a0 = ax.a
            ax.p, ax.v, ax.a = limit_step(
                ax.p, ax.v, g0, gv0, lim, frac * lim.velocity, s.dt, a0, ga
            )
            ax.j = (ax.a - a0) / s.dt

        if self.state == ENGAGING and all(
            abs(self.axes[n].p - cmd[n]) <= s.engaged_position_tol
            and abs(self.axes[n].v - cmd_v[n]) <= s.engaged_velocity_tol
            for n in AXES
        ):
            self._go(TRACKING, "on the commanded pose")

        self.measured = feedback
        trip = self._monitor(feedback)
        if trip:
            self.fault(trip)

        r, la = self.axes["roll"], self.axes["lateral"]
        return TickOut(
            t=t,
            state=self.state,
            roll=r.p,
            roll_rate=r.v,
            roll_acc=r.a,
            lateral=la.p,
            lateral_vel=la.v,
            lateral_acc=la.a,
            roll_cmd=cmd["roll"],
            lateral_cmd=cmd["lateral"],
            msg_roll=m.roll if m else None,
            msg_lateral=m.lateral if m else None,
            msg_t=m.t if m else None,
            seq=m.seq if m else None,
            changed=self._changed,
            msg_age=age,
        )

    def _monitor(self, feedback: dict[str, float] | None) -> str:
        """The outer monitor: the limited command and the measured pose against the wider
        bounds; any excess is a fault of the bridge or the platform, never of the input."""
        for name in AXES:
            mon: Monitor = getattr(self.s, f"{name}_monitor")
            ax = self.axes[name]
            for what, val, bound in (
                ("position", ax.p, mon.position),
                ("velocity", ax.v, mon.velocity),
                ("acceleration", ax.a, mon.acceleration),
                ("jerk", ax.j, mon.jerk),
            ):
                if not abs(val) <= bound:  # NaN trips too
                    return f"monitor: {name} {what} {val:.4g} beyond {bound:g}"
            if feedback is not None and name in feedback:
                meas = feedback[name]
                if not abs(meas) <= mon.position:
                    return f"monitor: measured {name} {meas:.4g} beyond {mon.position:g}"
                if not abs(meas - ax.p) <= mon.following_error:
                    return (
                        f"monitor: {name} following error {meas - ax.p:.4g} beyond "
                        f"{mon.following_error:g}"
                    )
        return ""

    def _go(self, new: str, reason: str) -> None:
        old = self.state
        if new == old:
            return
        self.state = new
        self.reason = reason
        if new in (PARKED, FADING, FAULT):
            self.consecutive_run = 0
        if new == PARKED:
            self.last_run = None
        note = f"{old}->{new}: {reason}"
        self._changed = note if self._changed is None else f"{self._changed}; {note}"
