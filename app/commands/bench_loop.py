"""``lrsim bench loop``: the same loop (model pilot, exact plant, no sinks) paced three ways
side by side: our ``WallClock``, ``pygame.time.Clock.tick(100)`` and
``Clock.tick_busy_loop(100)``. Every figure comes from each tick's recorded start time."""

from __future__ import annotations

import argparse
import time

from app.commands.bench_harness import Bench, Case, Column, Ratio, Report, Table, measure


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=5.0, help="length of each run (default 5)")
    p.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="SCHED_FIFO priority N for every pacing (Linux, needs privilege)",
    )


class PygameClock:
    """Clock-protocol adapter over ``pygame.time.Clock``: ``tick`` (SDL_Delay, ms steps) or
    ``tick_busy_loop`` (spins), so they can pace the very same loop."""

    realtime = True
    speed = 1.0

    def __init__(self, rate_hz: float, busy: bool, capacity: int) -> None:
        from app.clock import TickRecorder
        from io_devices.sdl import init_pygame

        self._pg = init_pygame()
        self.rate = rate_hz
        self.dt = 1.0 / rate_hz
        self.busy = busy
        self._rec = TickRecorder(capacity)

    def start(self) -> None:
        self._clock = self._pg.time.Clock()
        self._tick = self._clock.tick_busy_loop if self.busy else self._clock.tick
        self._cpu0 = time.process_time()
        self._t0 = time.perf_counter()

    def wait(self, k: int) -> float:
        self._tick(self.rate)
        t = time.perf_counter() - self._t0
        self._rec._record(t)
        return t

    def tick_times(self):
        return self._rec.tick_times()

    def stats(self) -> dict:
        from app.clock import tick_stats

        elapsed = time.perf_counter() - self._t0
        st = tick_stats(self.tick_times(), self.dt, time.process_time() - self._cpu0, elapsed)
        return {"clock": "pygame.tick_busy_loop" if self.busy else "pygame.tick", **st}


def measure_pacing(kind: str, seconds: float, cfg, rt_priority: int = 0) -> dict:
    from app.clock import WallClock
    from app.runs import RunSpec, fly
    from pilot_models.model_pilot import ModelPilot

    n = cfg.timing.ticks(seconds)
    rate = cfg.timing.rate_hz
    if kind == "wallclock":
        clock = WallClock(rate, capacity=n, realtime_priority=rt_priority)
        old = None
    else:
        from app.clock import raise_priority

        clock = PygameClock(rate, kind == "busy", n)
        old = raise_priority(rt_priority)
    src = ModelPilot(cfg)
    try:
        out = fly(RunSpec(cfg, input="model", duration_s=seconds, realtime=True), source=src,
                  clock=clock)
    finally:
        from app.clock import restore_priority

        restore_priority(old)
    t = clock.tick_times()
    return {
        "mean_rate_hz": (t.size - 1) / (t[-1] - t[0]),
        "mean_period_ms": out.timing["mean_period_ms"],
        "p99_period_err_ms": out.timing["period_err_p99_ms"],
        "cpu_percent": out.timing["cpu_percent"],
        "late_ticks": out.timing["late_ticks"],
    }


LABELS = {
    "wallclock": "lrsim WallClock",
    "tick": "pygame Clock.tick(100)",
    "busy": "pygame Clock.tick_busy_loop(100)",
}


def measure_loop(args: argparse.Namespace) -> Report:
    from app.config import load_config
    from app.errors import UsageError

    if not (0.2 <= args.seconds <= 600):
        raise UsageError(f"--seconds {args.seconds}: must be within 0.2..600")
    cfg = load_config(getattr(args, "config", None))
    res = measure(
        [Case(kind, label, lambda _, kind=kind: measure_pacing(kind, args.seconds, cfg,
                                                               args.rt_priority), timed=False)
         for kind, label in LABELS.items()],
        args.repeats,
    )
    med = {kind: res.medians(kind) for kind in LABELS}
    rate = cfg.timing.rate_hz
    table = Table(
        f"same loop, {args.seconds:g} s runs x {args.repeats}, medians (target {rate:g} Hz):",
        res,
        [Column("rate Hz", "mean_rate_hz"), Column("p99 |T-dt| ms", "p99_period_err_ms"),
         Column("CPU %", "cpu_percent", ".1f"), Column("late", "late_ticks", ".0f")],
        first="pacing",
        ratios=[Ratio("wallclock", "busy", "CPU WallClock vs busy loop", metric="cpu_percent",
                      fmt=".2f")],
        spread="p99_period_err_ms",
    )
    w, t = med["wallclock"], med["tick"]
    note = (f"  rate error: WallClock {abs(w['mean_rate_hz'] - rate):.3f} Hz vs "
            f"tick {abs(t['mean_rate_hz'] - rate):.3f} Hz")
    return Report([table], [note], {"seconds": args.seconds, "median": med})


BENCH = Bench("the loop paced by our WallClock vs pygame Clock.tick and tick_busy_loop",
              measure_loop, add_arguments, repeats=3, max_repeats=50,
              repeats_help="runs per pacing, interleaved")
