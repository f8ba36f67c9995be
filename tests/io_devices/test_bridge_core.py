"""The bridge's pure safety logic with a simulated clock: limiter bounds, state machine paths,
the latched FAULT and continuity of the published pose through every transition."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from app.config import load_config
from io_devices.bridge_core import (
    ENGAGING,
    FADING,
    FAULT,
    PARKED,
    TRACKING,
    BridgeCore,
    CoreSettings,
    Limits,
    limit_step,
)
from io_devices.motion_protocol import Message, Rejected


@pytest.fixture()
def settings() -> CoreSettings:
    return CoreSettings.from_config(load_config().bridge)


def run_msg(seq: int, roll: float = 0.2, lateral: float = -3.0, mode: str = "run",
            roll_rate: float = 0.0, lateral_vel: float = 0.0) -> Message:
    return Message(seq, seq * 0.01, 0, roll, lateral, roll_rate, lateral_vel, 0.0, mode)


def drive(core: BridgeCore, t_end: float, msgs_until: float | None, start_seq: int = 0,
          t0: float = 0.0, **pose):
    """Step the core at its rate; a run message every 10 ms until ``msgs_until``."""
    dt = core.s.dt
    out = []
    seq = start_seq
    n0 = int(round(t0 / dt))
    n1 = int(round(t_end / dt))
    for k in range(n0, n1):
        t = k * dt
        res = []
        if msgs_until is not None and t < msgs_until and k % 2 == 0:
            res.append(run_msg(seq, **pose))
            seq += 1
        out.append(core.step(t, res, None))
    return out, seq


def check_limits(outs, s: CoreSettings, scale: float = 1.0) -> None:
    """Every step within position, velocity, acceleration and jerk limits; |dv| <= a dt and
    |da| <= j dt."""
    for name in ("roll", "lateral"):
        lim: Limits = getattr(s, name)
        p = [getattr(o, name) for o in outs]
        v = [getattr(o, "roll_rate" if name == "roll" else "lateral_vel") for o in outs]
        a = [getattr(o, "roll_acc" if name == "roll" else "lateral_acc") for o in outs]
        for i in range(1, len(p)):
            assert abs(p[i]) <= lim.position + 1e-12
            assert abs(v[i]) <= lim.velocity * scale + 1e-12
            assert abs(v[i] - v[i - 1]) <= lim.acceleration * s.dt + 1e-12
            assert abs(a[i]) <= lim.acceleration
            assert abs(a[i] - a[i - 1]) <= lim.jerk * s.dt * (1 + 1e-9) + 1e-12
            # position is the exact integral of the velocity: continuous in both
            assert p[i] - p[i - 1] == pytest.approx(0.5 * (v[i] + v[i - 1]) * s.dt, abs=1e-12)


def test_limiter_moves_rest_to_rest_within_limits_and_stops_on_the_target() -> None:
    lim = Limits(4.5, 1.5, 2.0)
    dt = 0.005
    p = v = 0.0
    ps, vs = [p], [v]
    for _ in range(2000):
        p, v, a = limit_step(p, v, -3.66, 0.0, lim, lim.velocity, dt)
        assert abs(a) <= lim.acceleration
        ps.append(p)
        vs.append(v)
    assert ps[-1] == pytest.approx(-3.66, abs=1e-9)
    assert max(abs(x) for x in vs) == pytest.approx(lim.velocity)  # cruises at the limit
    assert min(ps) >= -3.66 - 1e-9  # never overshoots the target
    assert all(b <= a + 1e-15 for a, b in zip(ps, ps[1:]))  # monotone
    # reach time: accelerate at a_max, cruise, brake along the a_max/2 curve
    k_reach = next(i for i, x in enumerate(ps) if abs(x + 3.66) < 1e-3)
    bound = 3.66 / 1.5 + 1.5 / 2.0 + 1.5 / 1.0
    assert k_reach * dt <= bound + 0.1


@pytest.mark.parametrize("rate_hz", [10.0, 100.0, 200.0, 1000.0])
def test_limiter_settles_without_overshoot_at_any_rate(rate_hz: float) -> None:
    lim = Limits(0.6, 1.0, 4.0)
    dt = 1.0 / rate_hz
    p = v = 0.0
    ps = []
    for _ in range(int(5.0 / dt)):
        p, v, a = limit_step(p, v, 0.5, 0.0, lim, lim.velocity, dt)
        assert abs(v) <= lim.velocity and abs(a) <= lim.acceleration
        ps.append(p)
    assert max(ps) <= 0.5 + 1e-12 and ps[-1] == pytest.approx(0.5, abs=1e-5)


def test_default_yaml_is_the_dataclass_defaults() -> None:
    from app.config import Config

    cfg = load_config()
    assert cfg.bridge == Config().bridge and cfg.motion == Config().motion


def test_limiter_never_passes_the_position_limit_even_chasing_a_fast_target() -> None:
    lim = Limits(0.6, 1.0, 4.0)
    dt = 0.005
    p, v = 0.0, 0.9
    for _ in range(1000):
        p, v, _ = limit_step(p, v, 0.6, 1.0, lim, lim.velocity, dt)  # target at the limit
        assert p <= 0.6 + 1e-12
    assert p == pytest.approx(0.6, abs=1e-6) and abs(v) < 1e-3


def test_limiter_tracks_a_smooth_command_closely() -> None:
    lim = Limits(0.6, 1.0, 4.0)
    dt = 0.005
    p = v = 0.0
    err = []
    for k in range(2000):
        t = k * dt
        g, gv = 0.2 * math.sin(2.0 * t), 0.4 * math.cos(2.0 * t)
        p, v, _ = limit_step(p, v, g, gv, lim, lim.velocity, dt)
        if t > 1.0:
            err.append(abs(p - 0.2 * math.sin(2.0 * (t + dt))))
    assert max(err) < 2e-3


def test_engage_track_then_stale_stream_fades_to_parked(settings: CoreSettings) -> None:
    core = BridgeCore(settings)
    outs, seq = drive(core, 10.0, msgs_until=6.0)
    states = [o.state for o in outs]
    dt = settings.dt
    # PARKED until the 10th run message (at 90 ms), then ENGAGING
    k_eng = states.index(ENGAGING)
    assert k_eng * dt == pytest.approx(0.09, abs=1e-9)
    assert all(s == PARKED for s in states[:k_eng])
    assert all(o.roll == 0.0 and o.lateral == 0.0 for o in outs[:k_eng])
    k_trk = states.index(TRACKING)
    trk = outs[k_trk + 10]
    assert trk.roll == pytest.approx(0.2, abs=2e-3)
    assert trk.lateral == pytest.approx(-3.0, abs=2e-3)
    # engaging moves at most at half the velocity limits
    assert max(abs(o.lateral_vel) for o in outs[k_eng:k_trk]) <= 0.5 * 1.5 + 1e-12
    # the last message at 5.99 s; stale after 100 ms of silence -> FADING, then PARKED
    k_fade = states.index(FADING)
    assert k_fade * dt == pytest.approx(5.99 + 0.1 + dt, abs=1.5 * dt)
    assert outs[k_fade].changed.endswith("stale stream")
    assert states[-1] == PARKED
    assert abs(outs[-1].lateral) <= settings.parked_position_tol
    check_limits(outs, settings)


@pytest.mark.parametrize("mode,reason", [("end", "end of stream"), ("hold", "simulator holds")])
def test_end_or_hold_fade_at_once(settings: CoreSettings, mode: str, reason: str) -> None:
    core = BridgeCore(settings)
    outs, seq = drive(core, 6.0, msgs_until=6.0)
    assert core.state == TRACKING
    out = core.step(6.0, [run_msg(seq, mode=mode)], None)
    assert out.state == FADING and out.changed.endswith(reason)


def test_repeated_invalid_input_fades_while_single_rejects_do_not(settings: CoreSettings) -> None:
    core = BridgeCore(settings)
    outs, seq = drive(core, 6.0, msgs_until=6.0)
    assert core.state == TRACKING
    dt = settings.dt
    k = int(round(6.0 / dt))
    bad = Rejected("not_finite", "roll = nan")
    for i in range(9):  # nine rejects within a second: still tracking
        core.step((k + 2 * i) * dt, [run_msg(seq + i), bad], None)
    assert core.state == TRACKING
    out = core.step((k + 20) * dt, [bad], None)
    assert out.state == FADING and out.changed.endswith("repeated invalid input")


def test_stop_request_fades_and_is_done_once_parked(settings: CoreSettings) -> None:
    core = BridgeCore(settings)
    outs, seq = drive(core, 4.0, msgs_until=10.0)
    core.request_stop()
    more, _ = drive(core, 12.0, msgs_until=12.0, start_seq=seq, t0=4.0)
    states = [o.state for o in more]
    assert states[0] == FADING
    k_park = states.index(PARKED)
    assert all(s == FADING for s in states[:k_park])
    assert core.done
    # run messages keep coming, but a stopping bridge never engages again
    assert set(states[k_park:]) == {PARKED}
    check_limits(outs + more, settings)


def test_fault_latches_drives_to_neutral_and_resets_only_at_neutral(
    settings: CoreSettings,
) -> None:
    core = BridgeCore(settings)
    outs, seq = drive(core, 6.0, msgs_until=6.0)
    assert core.state == TRACKING
    t = 6.0
    # the platform reports a pose far from the command: following error trips the monitor
    out = core.step(t, [run_msg(seq)], {"roll": 0.2, "lateral": -2.0})
    assert out.state == FAULT and "following error" in core.fault_reason
    ok, why = core.reset()
    assert not ok and "neutral" in why
    seq += 1
    dt = settings.dt
    faults = [out]
    for k in range(1, 1400):  # valid run messages all along: FAULT stays latched
        faults.append(core.step(t + k * dt, [run_msg(seq + k)] if k % 2 == 0 else [], None))
    assert {o.state for o in faults} == {FAULT}
    assert abs(faults[-1].lateral) <= settings.parked_position_tol  # driven to neutral
    check_limits(outs + faults, settings)
    ok, why = core.reset()
    assert ok and core.state == PARKED
    # after the reset the stream engages again after N fresh run messages
    more, _ = drive(core, t + 1400 * dt + 0.5, msgs_until=100.0, start_seq=seq + 1400,
                    t0=t + 1400 * dt)
    assert ENGAGING in {o.state for o in more}


def test_monitor_trips_on_a_nan_measurement(settings: CoreSettings) -> None:
    core = BridgeCore(settings)
    out = core.step(0.0, [], {"roll": float("nan"), "lateral": 0.0})
    assert out.state == FAULT


def test_commands_beyond_the_limits_are_clamped(settings: CoreSettings) -> None:
    core = BridgeCore(settings)
    outs, _ = drive(core, 6.0, msgs_until=6.0, roll=0.95, lateral=9.0, roll_rate=9.0,
                    lateral_vel=15.0)  # all inside the envelope, beyond the limits
    assert max(o.roll_cmd for o in outs) == settings.roll.position
    assert max(o.lateral_cmd for o in outs) == settings.lateral.position
    assert outs[-1].roll == pytest.approx(settings.roll.position, abs=1e-6)
    check_limits(outs, settings)


def test_pose_is_continuous_through_every_transition(settings: CoreSettings) -> None:
    """ENGAGING interrupted half-way by an end, re-engage, track a moving command, stop."""
    core = BridgeCore(settings)
    outs, seq = drive(core, 1.0, msgs_until=1.0)
    assert core.state == ENGAGING
    outs.append(core.step(1.0, [run_msg(seq, mode="end")], None))
    more, seq = drive(core, 7.0, msgs_until=None, t0=1.0 + settings.dt)
    outs += more
    assert core.state == PARKED
    dt = settings.dt
    k0 = int(round(7.0 / dt))
    for k in range(k0, k0 + 2800):
        t = k * dt
        res = []
        if k % 2 == 0:
            seq += 1
            res = [Message(seq, t, 0, 0.3 * math.sin(t), -3.0 + math.sin(0.5 * t),
                           0.3 * math.cos(t), 0.5 * math.cos(0.5 * t), 0.0, "run")]
        outs.append(core.step(t, res, None))
        if k == k0 + 2000:
            core.request_stop()
    states = [o.state for o in outs]
    for s in (ENGAGING, TRACKING, FADING, PARKED):
        assert s in states
    check_limits(outs, settings)


def test_engage_needs_n_run_messages_from_one_live_stream(settings: CoreSettings) -> None:
    """Nine run messages, a silence longer than the stale gap (the simulator died), then one
    message from a new one: that is one message of a live stream, not ten."""
    core = BridgeCore(settings)
    dt = settings.dt
    n = settings.engage_messages
    for i in range(n - 1):
        core.step(2 * i * dt, [run_msg(i)], None)
    t = 2 * (n - 1) * dt + settings.stale_s + 0.5
    assert core.step(t, [run_msg(100)], None).state == PARKED
    for i in range(1, n - 1):
        assert core.step(t + 2 * i * dt, [run_msg(100 + i)], None).state == PARKED
    assert core.step(t + 2 * (n - 1) * dt, [run_msg(100 + n - 1)], None).state == ENGAGING


# --- the jerk limit (third-order limiter)

LAT_J = Limits(4.5, 1.5, 2.0, 10.0)
ROLL_J = Limits(0.6, 1.0, 4.0, 40.0)


def run_limiter(lim: Limits, dt: float, n: int, target, p: float = 0.0, v: float = 0.0,
                a: float = 0.0, cap: float | None = None):
    """``n`` steps towards ``target(k) -> (g, gv, ga)``; (p, v, a) after every step."""
    out = []
    for k in range(n):
        g, gv, ga = target(k)
        p, v, a = limit_step(p, v, g, gv, lim, lim.velocity if cap is None else cap, dt, a, ga)
        out.append((p, v, a))
    return out


def check_steps(lim: Limits, dt: float, steps, a0: float = 0.0, cap: float | None = None) -> None:
    """Each step: |p| <= P, |v| <= cap, |a| <= A, |da| <= J dt, p the exact integral of v."""
    cap = lim.velocity if cap is None else cap
    prev_v, prev_a = None, a0
    prev_p = None
    for p, v, a in steps:
        assert abs(p) <= lim.position + 1e-12
        assert abs(v) <= cap + 1e-12
        assert abs(a) <= lim.acceleration
        assert abs(a - prev_a) <= lim.jerk * dt * (1 + 1e-9) + 1e-12
        if prev_v is not None:
            assert v - prev_v == pytest.approx(a * dt, abs=1e-12)
            assert p - prev_p == pytest.approx(0.5 * (v + prev_v) * dt, abs=1e-12)
        prev_p, prev_v, prev_a = p, v, a


@pytest.mark.parametrize("rate_hz", [10.0, 100.0, 200.0, 1000.0])
@pytest.mark.parametrize("lim,goal", [(LAT_J, -3.66), (ROLL_J, 0.5), (ROLL_J, 0.01),
                                      (LAT_J, 0.001)])
def test_jerk_limiter_moves_rest_to_rest_within_every_limit(rate_hz, lim, goal) -> None:
    """From rest to rest: within position, velocity, acceleration and jerk at every step, no
    overshoot, on the target at rest, and in no more time than accelerating (a_max, J),
    cruising at v_max and braking along the curve (a_max/2, J/2) take."""
    dt = 1.0 / rate_hz
    steps = run_limiter(lim, dt, int(12.0 / dt), lambda k: (goal, 0.0, 0.0))
    check_steps(lim, dt, steps)
    ps = [x[0] for x in steps]
    assert max(ps) <= goal + 1e-12 if goal > 0 else min(ps) >= goal - 1e-12
    p, v, a = steps[-1]
    assert p == pytest.approx(goal, abs=1e-6) and abs(v) < 1e-6 and abs(a) < 1e-6
    # reach time: accelerate (a_max, J), cruise, brake along the curve (a_max/2, J/2), then the
    # linear zone's exponential (gain K = min(20, 0.2/dt) per s) from wherever it starts to 1 mm
    d, vm, am, jm = abs(goal), lim.velocity, lim.acceleration, lim.jerk
    k_lin = min(20.0, 0.2 / dt)
    bound = (vm / am + am / jm + d / vm + vm / (am / 2) + (am / 2) / (jm / 2)
             + math.log(1.0 + d / 1e-3) / k_lin + 2 * dt)
    k_reach = next(i for i in range(len(ps)) if all(abs(x - goal) < 1e-3 for x in ps[i:]))
    assert k_reach * dt <= bound


def test_jerk_limiter_brakes_for_the_position_limit_and_the_engage_cap() -> None:
    """A target at the limit pulling outward at full speed, and an engage at half speed: the
    limits hold at every step (the safety filter), the pose ends on the limit at rest."""
    dt = 0.005
    # at 0.7 rad/s and 3 rad/s^2: a brake from here stays within 1 rad/s (0.7 + 9/80)
    steps = run_limiter(ROLL_J, dt, 1000, lambda k: (0.6, 1.0, 4.0), v=0.7, a=3.0)
    check_steps(ROLL_J, dt, steps, a0=3.0)
    assert steps[-1][0] == pytest.approx(0.6, abs=1e-6) and abs(steps[-1][1]) < 1e-3
    steps = run_limiter(LAT_J, dt, 2000, lambda k: (-3.66, 0.0, 0.0), cap=0.75)
    check_steps(LAT_J, dt, steps, cap=0.75)
    assert max(abs(x[1]) for x in steps) == pytest.approx(0.75, abs=1e-9)  # cruises at the cap


@hsettings(max_examples=200, deadline=None)
@given(
    st.sampled_from([(LAT_J, 1.0), (ROLL_J, 1.0), (LAT_J, 0.5), (ROLL_J, 0.5)]),
    st.sampled_from([0.001, 0.005, 0.01, 0.1]),
    st.lists(st.tuples(st.integers(1, 400), st.floats(-1.2, 1.2), st.floats(-1.5, 1.5),
                       st.floats(-1.5, 1.5)), min_size=1, max_size=12),
)
def test_jerk_limiter_keeps_every_limit_whatever_the_target_does(case, dt, pieces) -> None:
    """Targets that jump anywhere (beyond the limits too, with any rate and acceleration, as
    the core clamps them): no step ever leaves the limits or the velocity cap."""
    lim, frac = case
    cap = frac * lim.velocity
    ks = []
    for n, g, gv, ga in pieces:
        ks += [(g * lim.position, gv * lim.velocity, ga * lim.acceleration)] * n

    def target(k):
        g, gv, ga = ks[k]
        return (max(-lim.position, min(lim.position, g)),
                max(-lim.velocity, min(lim.velocity, gv)),
                max(-lim.acceleration, min(lim.acceleration, ga)))

    check_steps(lim, dt, run_limiter(lim, dt, len(ks), target, cap=cap), cap=cap)


def test_jerk_limited_in_every_state_and_tracking_is_the_cue(settings: CoreSettings) -> None:
    """The real cue (SPEC §10, from the batch kernel) at 100 Hz into the 200 Hz core: every
    step's |da|/dt within the jerk limit while PARKED, ENGAGING, TRACKING and FADING; once
    settled the pose is 0.5 phi and 0.06 (y - D/2) at the same instant (on the ticks between
    two messages, halfway between their frames; before, it was the next frame's, 5 ms
    ahead of the cue); the fade
    after the stream stops ends at neutral."""
    from io_devices.motion import cue
    from pilot_models.batch import simulate
    from plant import channels as ch
    from plant.helicopter import Rates

    cfg = load_config()
    rates = Rates(cfg)
    frames = simulate(cfg, seed=0, duration_s=30.0)
    cues = [cue(f, cfg, rates) for f in frames]
    core = BridgeCore(settings)
    dt = settings.dt
    n_msgs = len(cues) - 1
    outs = []
    for k in range(2 * n_msgs + 2000):
        res = []
        if k % 2 == 0 and k // 2 < n_msgs:
            i = k // 2
            c = cues[i]
            res = [Message(i, i * 0.01, 0, c["roll"], c["lateral"], c["roll_rate"],
                           c["lateral_vel"], c["lateral_acc"], "run")]
        outs.append(core.step(k * dt, res, None))
    check_limits(outs, settings)
    states = [o.state for o in outs]
    for name, acc in (("roll", "roll_acc"), ("lateral", "lateral_acc")):
        jerk = getattr(settings, name).jerk
        seen = set()
        for i in range(1, len(outs)):
            d = abs(getattr(outs[i], acc) - getattr(outs[i - 1], acc)) / dt
            assert d <= jerk * (1 + 1e-9), (name, states[i], i, d)
            seen.add(states[i])
        assert seen == {PARKED, ENGAGING, TRACKING, FADING}
    k_trk = states.index(TRACKING)
    settled = [k for k in range(k_trk + 200, 2 * n_msgs - 1) if k % 2 == 1]
    assert len(settled) > 1000 and all(states[k] == TRACKING for k in settled)
    for k in settled:  # the pose sent at t is the cue at t, halfway between two frames
        f = 0.5 * (frames[(k - 1) // 2] + frames[(k + 1) // 2])
        assert outs[k].roll == pytest.approx(0.5 * f[ch.PHI], abs=1e-3)
        assert outs[k].lateral == pytest.approx(0.06 * (f[ch.Y] - 60.96), abs=1e-5)
    assert states[-1] == PARKED
    assert abs(outs[-1].roll) < 1e-9 and abs(outs[-1].lateral) < 1e-9


def test_monitor_trips_on_a_jerk_beyond_its_bound(settings: CoreSettings) -> None:
    """A corrupted acceleration (beyond the limit) is pulled back at once; that step's jerk
    is beyond the monitor's bound: FAULT."""
    core = BridgeCore(settings)
    core.axes["roll"].a = 5.0
    out = core.step(0.0, [], None)
    assert out.state == FAULT and "roll jerk" in core.fault_reason


def test_a_stalled_stream_holds_its_last_pose_at_rest(settings: CoreSettings) -> None:
    """Tracking a command moving at 0.1 rad/s, the messages stop (the stream is not stale
    yet): past the extrapolation horizon the command is the extrapolated pose at rest, and the
    pose stops on it; it does not carry on at the last rate (before: 9.5 mrad beyond it, and
    resting there), overshooting at most the braking curve's stop from that rate."""
    import dataclasses

    s = dataclasses.replace(settings, stale_s=0.5)
    core = BridgeCore(s)
    dt = s.dt
    k_end = int(round(6.0 / dt))
    for k in range(k_end):
        t = k * dt
        res = [Message(k, t, 0, -0.3 + 0.3 * t / 6.0 * 2.0, 0.0, 0.1, 0.0, 0.0, "run")] if (
            k % 2 == 0) else []
        out = core.step(t, res, None)
    assert out.state == TRACKING and out.roll_rate == pytest.approx(0.1, abs=1e-3)
    last_t = (k_end - 2) * dt  # the last message
    held = core.last_run.roll + 0.1 * s.extrapolate_s
    outs = [core.step(k * dt, [], None) for k in range(k_end, k_end + int(0.45 / dt))]
    assert all(o.state == TRACKING for o in outs)
    assert all(o.roll_cmd == pytest.approx(held, abs=1e-12) for o in outs if o.t - last_t > 0.021)
    a_b, j_b = s.roll.acceleration / 2, s.roll.jerk / 2
    over = 0.1**2 / (2 * a_b) + 0.1 * a_b / (2 * j_b)  # the braking curve's stop from 0.1 rad/s
    assert max(o.roll for o in outs) <= held + over
    assert outs[-1].roll == pytest.approx(held, abs=1e-4) and abs(outs[-1].roll_rate) < 1e-3


@pytest.mark.parametrize("phase_ms", [0.2, 1.3, 2.6, 4.1, 4.9])
def test_tracking_is_the_cue_at_the_same_instant_whatever_the_phase(
        settings: CoreSettings, phase_ms: float) -> None:
    """Messages stamped on the bridge's clock (``stamp_origin_ns``) arrive at any phase of its
    200 Hz tick, 0.1 ms after their send: the command is the cue extrapolated by each
    message's real age, and the step lands on it, so the pose is the cue at the tick's instant
    within 0.1 mrad and 0.1 mm, at the cue's peak rates (roll 0.7 rad/s, lateral 1.07 m/s,
    docs/MOTION.md "Limits"). Before: extrapolated from the arrival tick (lagging by the
    arrival's phase) and landing a tick ahead: roll 0.16 to 3.4 mrad off, by the phase."""
    core = BridgeCore(settings)
    core.stamp_origin_ns = 0
    dt = settings.dt

    def cue(t: float) -> tuple[float, float, float, float, float]:
        w1, w2 = 0.7 / 0.3, 1.07 / 3.66  # roll 0.3 sin(w1 t): 0.7 rad/s; lateral 1.07 m/s
        return (0.3 * math.sin(w1 * t), 0.7 * math.cos(w1 * t), -3.66 * math.cos(w2 * t),
                1.07 * math.sin(w2 * t), 1.07 * w2 * math.cos(w2 * t))

    seq, sent = 0, phase_ms * 1e-3
    err = []
    for k in range(int(30.0 / dt)):
        t = k * dt
        res = []
        while sent + 1e-4 <= t:  # arrived 0.1 ms after its send
            r, rr, y, yv, ya = cue(sent)
            res.append(Message(seq, sent, int(round(sent * 1e9)), r, y, rr, yv, ya, "run"))
            seq, sent = seq + 1, sent + 0.01
        out = core.step(t, res, None)
        if t > 15.0:
            assert out.state == TRACKING
            r, _, y, _, _ = cue(t)
            err.append((abs(out.roll - r), abs(out.lateral - y)))
    assert max(e[0] for e in err) < 1e-4 and max(e[1] for e in err) < 1e-4
