"""The last-resort fade (io_devices/bridge_rescue.py) on its own: from any pose the limiter can
leave behind, every tick within position, velocity, acceleration and jerk, ending exactly at
neutral."""

from __future__ import annotations

import os

import pytest
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from io_devices.bridge_core import Limits, limit_step, stop_ahead
from io_devices.bridge_rescue import AxisFade

LAT = Limits(4.5, 1.5, 2.0, 10.0)
ROLL = Limits(0.6, 1.0, 4.0, 40.0)


def fade(lim: Limits, dt: float, p: float, v: float, a: float, max_s: float = 120.0):
    ax = AxisFade(p, v, a, lim.position, lim.velocity, lim.acceleration, lim.jerk, dt)
    out = [(p, v, a)]
    while not ax.done:
        out.append(ax.sample())
        assert len(out) * dt < max_s, "the fade does not end"
    return out, ax


def check_fade(lim: Limits, dt: float, out) -> None:
    """Every sample and every change over a tick within the limits; the last sample neutral."""
    tol = 1e-9
    for (p0, v0, a0), (p1, v1, a1) in zip(out, out[1:]):
        assert abs(p1) <= lim.position * (1 + tol)
        assert abs(v1) <= lim.velocity * (1 + tol)
        assert abs(a1) <= lim.acceleration * (1 + tol)
        assert abs(p1 - p0) / dt <= lim.velocity * (1 + tol)
        assert abs(v1 - v0) / dt <= lim.acceleration * (1 + tol)
        assert abs(a1 - a0) / dt <= lim.jerk * (1 + tol)
    assert out[-1] == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("dt", [0.005, 0.001, 0.05])
@pytest.mark.parametrize("lim,start", [
    (LAT, (-1.2, -0.75, 0.0)),  # mid-engage at the engage cap
    (LAT, (-3.66, 0.0, 0.0)),  # at rest at the course's start
    (LAT, (3.0, 1.3, 1.5)),  # fast, accelerating outward (1.3 + 1.5^2 / 20 < 1.5 m/s)
    (ROLL, (0.3, -0.6, -3.5)),
    (ROLL, (1e-7, 0.0, 0.0)),  # a residual
])
def test_the_fade_keeps_every_limit_and_ends_at_neutral(lim, start, dt) -> None:
    out, _ = fade(lim, dt, *start)
    check_fade(lim, dt, out)
    # no slower than a stop and a rest-to-rest move at a fraction of the limits need
    p, v, a = start
    d = abs(p) + v * v / lim.acceleration + 1.0
    bound = (6.0 * d / lim.velocity + 4.0 * (d / lim.acceleration) ** 0.5
             + 10.0 * (d / lim.jerk) ** (1 / 3) + 4.0 * lim.acceleration / lim.jerk + 1.0)
    assert len(out) * dt <= bound


def test_heading_for_the_limit_at_speed_it_brakes_first() -> None:
    """Near the limit at speed no smooth stop fits: it brakes as hard as the jerk allows (the
    limiter certified that brake) and plans once it can."""
    dt = 0.005
    v, a = 1.5, 0.0
    p = LAT.position - stop_ahead(v, a, LAT.acceleration, LAT.jerk) - 1e-3  # 1 mm to spare
    out, ax = fade(LAT, dt, p, v, a)
    assert ax.braked > 0
    check_fade(LAT, dt, out)
    assert max(x[0] for x in out) <= LAT.position - 1e-3 + 1e-9


def test_from_a_state_no_brake_can_save_it_still_ends() -> None:
    """Faster than any brake can stop before the limit (only a broken core leaves that): it
    brakes, passes the limit by what it must, never further, and still ends at neutral."""
    dt = 0.005
    out, ax = fade(LAT, dt, 4.0, 1.5, 0.0)
    beyond = 4.0 + stop_ahead(1.5, 0.0, LAT.acceleration, LAT.jerk)
    assert max(x[0] for x in out) <= beyond + 1e-9 and out[-1] == (0.0, 0.0, 0.0)


def test_a_start_beyond_a_limit_never_goes_further() -> None:
    """A pose already beyond a limit (only a broken core could leave one) still fades: it
    never goes further than where it is."""
    dt = 0.005
    out, _ = fade(ROLL, dt, 0.65, 0.0, 0.0)
    assert max(x[0] for x in out) <= 0.65 and out[-1] == (0.0, 0.0, 0.0)


def test_at_neutral_there_is_nothing_to_do() -> None:
    out, ax = fade(ROLL, 0.005, 0.0, 0.0, 0.0)
    assert ax.done and out == [(0.0, 0.0, 0.0)]


@hsettings(max_examples=int(os.environ.get("LRSIM_RESCUE_EXAMPLES", "150")), deadline=None)
@given(
    st.sampled_from([LAT, ROLL]),
    st.sampled_from([0.005, 0.001, 0.02]),
    st.lists(st.tuples(st.integers(1, 300), st.floats(-1.2, 1.2), st.floats(-1.0, 1.0),
                       st.floats(-1.0, 1.0)), min_size=1, max_size=6),
)
def test_from_any_pose_the_limiter_reaches_the_fade_keeps_the_limits(lim, dt, pieces) -> None:
    """Drive the real limiter with targets that jump anywhere, stop it at a random moment
    (that is where the fault strikes), fade from there."""
    p = v = a = 0.0
    for n, g, gv, ga in pieces:
        for _ in range(n):
            p, v, a = limit_step(
                p, v, max(-lim.position, min(lim.position, g * lim.position)),
                gv * lim.velocity, lim, lim.velocity, dt, a, ga * lim.acceleration)
    out, _ = fade(lim, dt, p, v, a)
    check_fade(lim, dt, out)


@pytest.mark.parametrize("start", [
    (0.5999999999997663, -0.0012134314048609734, -0.12134313985473451),  # found by hypothesis
    (0.6, -0.001, -0.1),
    (-0.6, 0.001, 0.1),
    (0.6, 0.0, 0.0),
])
def test_at_a_limit_moving_slowly_away_the_fade_does_not_cross_it(start) -> None:
    """Within the planner's margin of a limit, every plan used to be refused and the brake
    against the (slow, outward-of-the-limit) motion reversed it, over the limit by 0.1 mrad."""
    out, ax = fade(ROLL, 0.02, *start)
    check_fade(ROLL, 0.02, out)
    assert ax.braked == 0  # planned from the start


def test_moving_slowly_away_while_accelerating_hard_towards_a_limit_the_fade_keeps_it() -> None:
    """Found by hypothesis in a fresh clone (CI, 2026-12-19): the limiter's own state 25 mrad
    below the roll limit, moving down at 22 mrad/s but accelerating up at 3.6 rad/s^2. The
    brake took the velocity's sign as the motion and pushed the acceleration further up: the
    fade crossed the limit by 0.09 mm. The motion that counts is the one once the
    acceleration is ramped out at the jerk limit."""
    lim, dt = ROLL, 0.005
    p = v = a = 0.0
    for n, g, gv, ga in [(15, 0.0, -1.0, 0.0), (256, 0.359375, 1.0, 1.0)]:
        for _ in range(n):
            p, v, a = limit_step(p, v, g * lim.position, gv * lim.velocity, lim, lim.velocity,
                                 dt, a, ga * lim.acceleration)
    assert (p, v, a) == pytest.approx((0.5747895, -0.0219368, 3.6), abs=1e-6)
    out, _ = fade(lim, dt, p, v, a)
    check_fade(lim, dt, out)


def test_moving_up_fast_while_braking_hard_just_below_a_limit_the_fade_keeps_it() -> None:
    """Found by hypothesis in a fresh worktree (2026-12-22), the mirror of the case above: the
    limiter's state 24 mrad below the roll limit, moving up at 0.34 rad/s and braking at
    0.66 rad/s^2. Once the brake reached 3.9 rad/s^2, its velocity with the acceleration
    ramped out pointed down (``ahead`` < 0), so the brake eased off against "down" while the
    axis still rose: over the limit by 0.9 mrad. The way up, 3 mm from the limit, is the one
    with less room."""
    lim, dt = ROLL, 0.005
    p = v = a = 0.0
    for _ in range(208):
        p, v, a = limit_step(p, v, 0.0, lim.velocity, lim, lim.velocity, dt, a,
                             lim.acceleration)
    assert (p, v, a) == pytest.approx((0.5759956, 0.3385142, -0.6624611), abs=1e-6)
    out, ax = fade(lim, dt, p, v, a)
    assert ax.braked > 0
    check_fade(lim, dt, out)
