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

from app.commands.bench_harness import Bench, Case, Column, Ratio, Report, Table, measure


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--realtime-s", type=float, default=10.0, metavar="S",
                   help="length of each real-time run (default 10 s; 0 skips them)")
    p.add_argument("--dir", default=None, metavar="DIR",
                   help="where the recordings go (default: a temporary folder; use the lab's "
                   "data disk to measure it)")


def measure_record(args: argparse.Namespace) -> Report:
    import tempfile
    import time

    import numpy as np

    from app.config import load_config
    from app.errors import UsageError
    from app.loop import SinkBase
    from app.runs import RunSpec, fly

    if not 0 <= args.realtime_s <= 3600:  # NaN fails this too
        raise UsageError(f"--realtime-s {args.realtime_s}: must be within 0..3600 s")
    cfg = load_config()
    n = cfg.timing.ticks()

    class Walls(SinkBase):
        def __init__(self) -> None:
            self.wall = np.zeros(0)

        def start(self, info) -> None:
            self.wall = np.full(info.timeline.n_ticks, np.nan)

        def on_frame(self, k: int, frame) -> None:
            self.wall[k] = frame[1]

    def headless(recorded: bool):
        def fn(i: int) -> dict:
            rec = f"{tmp}/h{i}.lrrun" if recorded else None
            c0, t0 = time.process_time(), time.perf_counter()
            out = fly(RunSpec(cfg, input="model", seed=i, record=rec))
            whole = time.perf_counter() - t0
            return {"loop_s": out.timing["elapsed_s"], "loop_cpu_s": out.timing["loop_cpu_s"],
                    "whole_s": whole, "cpu_s": time.process_time() - c0}
        return fn

    def realtime(recorded: bool):
        def fn(_: int) -> dict:
            w = Walls()
            out = fly(RunSpec(cfg, input="model", duration_s=args.realtime_s, realtime=True,
                              record=f"{tmp}/rt.lrrun" if recorded else None), sinks=[w])
            period = np.diff(w.wall[np.isfinite(w.wall)]) * 1e3
            return {
                "p50_ms": float(np.percentile(period, 50)),
                "p99_ms": float(np.percentile(period, 99)),
                "max_ms": float(period.max()),
                "late_ticks": int(out.timing["late_ticks"]),
            }
        return fn

    kinds = ("plain", "recorded")
    if args.dir is not None:
        from sessions.outputs import check_folder

        check_folder(args.dir, "--dir folder")
    with tempfile.TemporaryDirectory(dir=args.dir, prefix="lrsim-bench-") as tmp:
        fly(RunSpec(cfg, input="model"))  # compile / load the kernels
        res = measure([Case(k, k, headless(k == "recorded"), timed=False) for k in kinds],
                      args.repeats, alternate=True)
        rt = None
        if args.realtime_s > 0:
            rt = measure([Case(f"realtime_{k}", k, realtime(k == "recorded"), timed=False)
                          for k in kinds], 1)

    def cost(metric: str, label: str, key: str, paired: bool = False) -> Ratio:
        return Ratio("recorded", "plain", label, key, metric, paired=paired, change=True)

    tables = [Table(
        f"headless, {args.repeats} x 60 s RLFF runs each, medians (loop: its own elapsed time; "
        "whole run: also the file, fsyncs, close; CPU: both threads):",
        res,
        [Column("loop ticks/s", "loop_s", ".0f", lambda s: n / s),
         Column("loop thread CPU ms", "loop_cpu_s", ".2f", lambda s: s * 1e3),
         Column("whole run ms", "whole_s", ".1f", lambda s: s * 1e3),
         Column("CPU ms", "cpu_s", ".1f", lambda s: s * 1e3)],
        first="recorder",
        ratios=[cost("loop_s", "loop", "loop_cost_pct"),
                cost("loop_s", "loop (median of paired runs)", "loop_cost_pct_paired",
                     paired=True),
                cost("loop_cpu_s", "loop thread CPU (immune to other tenants)",
                     "loop_thread_cpu_cost_pct"),
                cost("whole_s", "whole run", "whole_run_cost_pct"),
                cost("cpu_s", "CPU", "cpu_cost_pct")],
        ratios_title="recording costs (recorded vs plain, same run)",
        spread="loop_s",
    )]
    med = {k: res.medians(k) for k in kinds}
    out = {
        "ticks_per_run": n,
        "runs": args.repeats,
        "loop_ticks_per_s": {k: n / m["loop_s"] for k, m in med.items()},
        "whole_run_s": {k: m["whole_s"] for k, m in med.items()},
        "loop_thread_cpu_s": {k: m["loop_cpu_s"] for k, m in med.items()},
        "cpu_s": {k: m["cpu_s"] for k, m in med.items()},
    }
    if rt is not None:
        tables.append(Table(
            f"real time ({args.realtime_s:g} s each, WallClock), tick period:", rt,
            [Column("p50 ms", "p50_ms"), Column("p99 ms", "p99_ms"), Column("max ms", "max_ms"),
             Column("late ticks", "late_ticks", ".0f")],
            first="recorder", spread=None,
        ))
        out["realtime"] = {"duration_s": args.realtime_s, "clock": "WallClock",
                           **{k: {m: v[0] for m, v in rt.samples[f"realtime_{k}"].items()}
                              for k in kinds}}  # one run each
    return Report(tables, [], out)


BENCH = Bench("loop speed and tick timing with and without the recorder", measure_record,
              add_arguments, repeats=7, repeats_help="headless runs of each kind, interleaved",
              aliases=("--runs",))
