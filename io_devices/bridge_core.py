"""The bridge's safety logic as pure functions of time: the second-order limiter, the outer
monitor and the state machine. No sockets, no clock: ``BridgeCore.step`` takes the tick's time
and what arrived, so tests drive it with a simulated clock.

States (docs/MOTION.md)::

    PARKED --N valid "run"--> ENGAGING --converged--> TRACKING
    ENGAGING/TRACKING --stale | end | hold | invalid burst | stop--> FADING --neutral--> PARKED
    any --outer monitor trips--> FAULT (latched; driven to neutral; reset at neutral -> PARKED)

The limiter always runs, in every state: the pose sent to the platform is integrated from an
acceleration bounded by the limits, so it is continuous in position and velocity through every
transition, and every transition only changes the limiter's target.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from io_devices.motion_protocol import Message, Rejected

PARKED, ENGAGING, TRACKING, FADING, FAULT = "PARKED", "ENGAGING", "TRACKING", "FADING", "FAULT"
STATES = (PARKED, ENGAGING, TRACKING, FADING, FAULT)
STATE_CODE = {s: i for i, s in enumerate(STATES)}
AXES = ("roll", "lateral")


@dataclass(frozen=True)
class Limits:
    """Per-axis position, velocity and acceleration bounds (rad or m based)."""

    position: float
    velocity: float
    acceleration: float


@dataclass(frozen=True)
class Monitor:
    position: float
    velocity: float
    acceleration: float
    following_error: float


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
) -> tuple[float, float, float]:
    """One step of the second-order limiter: (p, v) -> (p', v', a) towards ``target``.

    The wanted velocity is the target's plus a braking-curve term, sign(e) min(sqrt(2 a_b |e|),
    K |e|) with a_b = a_max / 2, so the axis can always stop at the target; it is bounded by
    ``vel_cap`` (<= the velocity limit) and by the braking distance to either position limit.
    The acceleration that reaches it within one step is clamped to +-a_max, and the step
    integrates it exactly (p' = p + (v + v') dt / 2), so |v' - v| <= a_max dt always.
    """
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


@dataclass
class Axis:
    """The limited pose of one axis as sent to the platform."""

    p: float = 0.0
    v: float = 0.0
    a: float = 0.0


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
        """From ``cfg.bridge`` (app.config.Bridge)."""

        def lim(x) -> Limits:
            return Limits(x.position, x.velocity, x.acceleration)

        def mon(x) -> Monitor:
            return Monitor(x.position, x.velocity, x.acceleration, x.following_error)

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
    stop_requested: bool = False
    fault_reason: str = ""
    reason: str = "start"
    measured: dict[str, float] | None = None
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
            if r.mode == "run":
                self.consecutive_run += 1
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
        if engaged and m is not None:
            ahead = min(max(t - self.last_run_t, 0.0), s.extrapolate_s)
            goal = {"roll": (m.roll, m.roll_rate), "lateral": (m.lateral, m.lateral_vel)}
        else:
            ahead = 0.0
            goal = {"roll": (0.0, 0.0), "lateral": (0.0, 0.0)}
        frac = s.engage_velocity_fraction if self.state == ENGAGING else 1.0
        cmd = {}
        cmd_v = {}
        for name in AXES:
            lim: Limits = getattr(s, name)
            g, gv = goal[name]
            # the command's rate is clamped first, then extrapolated over the message gap,
            # then the pose clamped: a wild (but plausible) rate cannot push the target
            gv = _clamp(gv, -lim.velocity, lim.velocity)
            g = _clamp(g + gv * ahead, -lim.position, lim.position)
            cmd[name] = g
            cmd_v[name] = gv
            ax = self.axes[name]
            ax.p, ax.v, ax.a = limit_step(ax.p, ax.v, g, gv, lim, frac * lim.velocity, s.dt)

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
