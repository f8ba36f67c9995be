"""The wall clock: deadlines on the grid, never early, a stall is late but skips nothing.
No assertion here depends on how fast the machine is."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.clock import TickRecorder, WallClock, tick_stats, timing_line
from app.loop import SinkBase, run
from pilot_models.model_pilot import ModelPilot
from plant import channels as ch


def test_tick_stats_closed_form():
    dt = 0.01
    starts = dt * np.arange(101)
    starts[50] += 0.003  # one tick 3 ms late: periods 13 ms and 7 ms around it
    st = tick_stats(starts, dt, cpu_s=0.25, elapsed_s=1.0)
    assert st["mean_period_ms"] == pytest.approx(10.0)
    assert st["period_err_max_ms"] == pytest.approx(3.0)
    assert st["period_err_p50_ms"] == pytest.approx(0.0, abs=1e-9)
    assert st["lateness_max_ms"] == pytest.approx(3.0)
    assert st["late_count"] == 1 and st["ticks_timed"] == 101
    assert st["cpu_percent"] == pytest.approx(25.0)
    assert "mean period 10.0000 ms" in timing_line({"clock": "wall", **st, "late_ticks": 1})


def test_recorder_grows():
    r = TickRecorder(capacity=16)
    for i in range(100):
        r._record(float(i))
    assert np.array_equal(r.tick_times(), np.arange(100.0))


class Stall(SinkBase):
    """Blocks 45 ms at tick 3, like a hiccup of the machine."""

    def __init__(self) -> None:
        self.events: list[tuple[int, str]] = []
        self.t: list[float] = []

    def on_event(self, k, name, data):
        self.events.append((k, name))

    def on_frame(self, k, frame):
        self.t.append(float(frame[ch.T]))
        if k == 3:
            time.sleep(0.045)


def test_never_early_and_a_stall_skips_no_sim_time(cfg):
    clock = WallClock(cfg.timing.rate_hz, capacity=8)  # grows past 8
    stall = Stall()
    out = run(cfg, clock, ModelPilot(cfg), [stall], duration_s=0.3)
    starts = clock.tick_times()
    k = np.arange(starts.size)
    assert out.complete and starts.size == 30
    assert np.all(starts >= k * 0.01 - 1e-9)  # never before its deadline (up to rounding)
    assert np.all(np.diff(starts) > 0)
    assert stall.t == pytest.approx(list(k * 0.01))  # simulated time stays on the grid
    late = [kk for kk, name in stall.events if name == "late_tick"]
    assert 4 in late  # tick 4 was due at 40 ms but tick 3 ran until >= 75 ms
    assert out.timing["late_ticks"] >= 1 and out.timing["clock"] == "wall"
    assert out.timing["ticks_timed"] == 30 and out.timing["lateness_max_ms"] >= 35.0


def test_realtime_priority_is_restored_after_the_run(cfg):
    import os

    before = os.sched_getscheduler(0) if hasattr(os, "sched_getscheduler") else None
    clock = WallClock(cfg.timing.rate_hz, realtime_priority=5)
    out = run(cfg, clock, ModelPilot(cfg), [], duration_s=0.1)
    assert out.complete
    assert out.timing["priority"] in ("SCHED_FIFO 5", "normal (real-time priority refused)")
    if out.timing["priority"] == "SCHED_FIFO 5":
        assert out.timing["spin_ms"] == pytest.approx(1e3 * WallClock.SPIN_FIFO_S)
    if before is not None:
        assert os.sched_getscheduler(0) == before
