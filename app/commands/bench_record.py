"""``lrsim bench record``: what recording costs.

1. The headless tick loop (SimClock, RLFF model pilot with remnant, 60 s runs) with and
   without the Recorder, interleaved, medians: loop ticks/s (the loop's own elapsed time)
   and whole runs (also creating the file, the header's fsync and the closing write+fsync),
   in wall time and in process CPU time (both threads; steadier on a shared machine).
2. A short real-time run with and without recording: the p99 of the tick period (from the
   wall channel), both on the lab's ``WallClock`` (the clock of ``lrsim run``).
"""

from __future__ import annotations

import argparse

HELP = "loop speed and tick timing with and without the recorder"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=int, default=7, help="headless runs of each kind (default 7)")
    p.add_argument("--realtime-s", type=float, default=10.0, metavar="S",
                   help="length of each real-time run (default 10 s; 0 skips them)")
    p.add_argument("--dir", default=None, metavar="DIR",
                   help="where the recordings go (default: a temporary folder; use the lab's "
                   "data disk to measure it)")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def main(args: argparse.Namespace) -> int:
    import statistics
    import tempfile
    import time

    import numpy as np

    from app.clock import SimClock, WallClock
    from app.commands.common import print_json
    from app.config import load_config
    from app.errors import UsageError
    from app.loop import SinkBase, run
    from pilot_models.model_pilot import ModelPilot
    from sessions.recorder import Recorder

    if args.runs < 1 or args.realtime_s < 0:
        raise UsageError("--runs must be >= 1 and --realtime-s >= 0")
    cfg = load_config()
    n = cfg.timing.ticks()

    class Walls(SinkBase):
        def __init__(self) -> None:
            self.wall = np.zeros(0)

        def start(self, info) -> None:
            self.wall = np.full(info.timeline.n_ticks, np.nan)

        def on_frame(self, k: int, frame) -> None:
            self.wall[k] = frame[1]

    with tempfile.TemporaryDirectory(dir=args.dir, prefix="lrsim-bench-") as tmp:
        run(cfg, SimClock(), ModelPilot(cfg), [], seed=0)  # compile / load the kernels
        loop = {"plain": [], "recorded": []}
        whole = {"plain": [], "recorded": []}
        cpu = {"plain": [], "recorded": []}
        lcpu = {"plain": [], "recorded": []}
        for i in range(args.runs):
            for kind in ("plain", "recorded") if i % 2 == 0 else ("recorded", "plain"):
                sinks = [Recorder(f"{tmp}/h{i}.lrrun")] if kind == "recorded" else []
                c0, t0 = time.process_time(), time.perf_counter()
                out = run(cfg, SimClock(), ModelPilot(cfg), sinks, seed=i)
                whole[kind].append(time.perf_counter() - t0)
                cpu[kind].append(time.process_time() - c0)
                loop[kind].append(out.timing["elapsed_s"])
                lcpu[kind].append(out.timing["loop_cpu_s"])
        med = {k: statistics.median(v) for k, v in loop.items()}
        medw = {k: statistics.median(v) for k, v in whole.items()}
        medc = {k: statistics.median(v) for k, v in cpu.items()}
        medl = {k: statistics.median(v) for k, v in lcpu.items()}
        res = {
            "ticks_per_run": n,
            "runs": args.runs,
            "loop_ticks_per_s": {k: n / v for k, v in med.items()},
            "loop_cost_pct": 100.0 * (med["recorded"] / med["plain"] - 1.0),
            "loop_cost_pct_paired": 100.0 * (statistics.median(
                r / p for r, p in zip(loop["recorded"], loop["plain"])) - 1.0),
            "whole_run_s": medw,
            "whole_run_cost_pct": 100.0 * (medw["recorded"] / medw["plain"] - 1.0),
            "loop_thread_cpu_s": medl,
            "loop_thread_cpu_cost_pct": 100.0 * (medl["recorded"] / medl["plain"] - 1.0),
            "cpu_s": medc,
            "cpu_cost_pct": 100.0 * (medc["recorded"] / medc["plain"] - 1.0),
        }
        print(f"headless, {args.runs} x 60 s RLFF runs each, medians:")
        print(f"  loop only : {n / med['plain']:>9.0f} ticks/s plain, "
              f"{n / med['recorded']:>9.0f} ticks/s recorded -> recording costs "
              f"{res['loop_cost_pct']:+.1f} % (median of paired runs: "
              f"{res['loop_cost_pct_paired']:+.1f} %)")
        print(f"  loop thread CPU: {medl['plain'] * 1e3:7.2f} ms plain, "
              f"{medl['recorded'] * 1e3:7.2f} ms recorded -> "
              f"{res['loop_thread_cpu_cost_pct']:+.1f} % (immune to other tenants)")
        print(f"  whole run : {medw['plain'] * 1e3:7.1f} ms plain, {medw['recorded'] * 1e3:7.1f} ms"
              f" recorded (file, fsyncs, close) -> {res['whole_run_cost_pct']:+.1f} %")
        print(f"  CPU (both threads): {medc['plain'] * 1e3:7.1f} ms plain, "
              f"{medc['recorded'] * 1e3:7.1f} ms recorded -> {res['cpu_cost_pct']:+.1f} %")
        if args.realtime_s > 0:
            rt = {}
            for kind in ("plain", "recorded"):
                w = Walls()
                sinks = [w] + ([Recorder(f"{tmp}/rt.lrrun")] if kind == "recorded" else [])
                clock = WallClock(cfg.timing.rate_hz, capacity=cfg.timing.ticks(args.realtime_s))
                out = run(cfg, clock, ModelPilot(cfg), sinks, seed=0, duration_s=args.realtime_s)
                period = np.diff(w.wall[np.isfinite(w.wall)]) * 1e3
                rt[kind] = {
                    "p50_ms": float(np.percentile(period, 50)),
                    "p99_ms": float(np.percentile(period, 99)),
                    "max_ms": float(period.max()),
                    "late_ticks": int(out.timing["late_ticks"]),
                }
            res["realtime"] = {"duration_s": args.realtime_s, "clock": "WallClock", **rt}
            print(f"real time ({args.realtime_s:g} s each, WallClock), tick period:")
            for kind, r in rt.items():
                print(f"  {kind:<9}: p50 {r['p50_ms']:.3f} ms  p99 {r['p99_ms']:.3f} ms  "
                      f"max {r['max_ms']:.3f} ms  late ticks {r['late_ticks']}")
    if args.json:
        print_json(res)
    return 0
