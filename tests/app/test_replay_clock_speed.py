"""WallClock at ``speed`` x real time (replay --speed): deadlines at k*dt/speed of wall time,
every time it hands out in run seconds. Only lower bounds on time (never early), which hold
on any machine."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.clock import WallClock, timing_line
from app.loop import SinkBase, run
from pilot_models.model_pilot import ModelPilot
from plant import channels as ch


class Walls(SinkBase):
    """The wall channel of every tick; blocks ``stall_s`` of wall time at tick 3."""

    def __init__(self, stall_s: float = 0.0) -> None:
        self.stall_s = stall_s
        self.wall: list[float] = []

    def on_frame(self, k, frame):
        self.wall.append(float(frame[ch.WALL]))
        if k == 3 and self.stall_s:
            time.sleep(self.stall_s)


def test_speed_scales_deadlines_and_reports_run_seconds(cfg):
    speed = 4.0
    clock = WallClock(cfg.timing.rate_hz, speed=speed, capacity=8)
    w = Walls()
    t0 = time.perf_counter()
    out = run(cfg, clock, ModelPilot(cfg), [w], duration_s=0.4)
    wall_s = time.perf_counter() - t0
    starts = clock.tick_times()
    k = np.arange(starts.size)
    assert out.complete and starts.size == 40
    # the frames' wall channel is the clock's run-second time of each tick
    assert np.array_equal(np.array(w.wall), starts)
    # never before its deadline: in run seconds tick k starts at >= k*dt ...
    assert np.all(starts >= k * 0.01 - 1e-9)
    # ... which is k*dt/speed of wall time: 39 ticks of 2.5 ms, not of 10 ms
    assert wall_s >= 39 * 0.01 / speed - 1e-6
    assert out.timing["speed"] == speed and out.timing["ticks_timed"] == 40
    assert "x4 (run seconds)" in timing_line({**out.timing, "late_ticks": 0})


def test_lateness_is_in_run_seconds(cfg):
    """A 45 ms wall stall at tick 3 at speed 2: tick 4 was due at 20 ms of wall time and
    starts after >= 15 + 45 ms, i.e. >= 120 ms of run time: >= 80 ms late in run seconds
    (at real time the same stall makes it >= 35 ms late)."""
    clock = WallClock(cfg.timing.rate_hz, speed=2.0)
    w = Walls(stall_s=0.045)
    out = run(cfg, clock, ModelPilot(cfg), [w], duration_s=0.2)
    starts = clock.tick_times()
    assert out.complete and starts[4] - 0.04 >= 0.080 - 1e-9
    assert out.timing["lateness_max_ms"] >= 80.0 and out.timing["late_ticks"] >= 1
    assert np.all(np.diff(starts) > 0)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_speed_must_be_positive_and_finite(bad):
    with pytest.raises(ValueError, match="speed"):
        WallClock(100.0, speed=bad)


def test_speed_one_is_the_default(cfg):
    clock = WallClock(cfg.timing.rate_hz)
    out = run(cfg, clock, ModelPilot(cfg), [], duration_s=0.05)
    assert clock.speed == 1.0 and out.timing["speed"] == 1.0
    assert timing_line({**out.timing, "late_ticks": 0}).startswith("wall clock: mean period")
