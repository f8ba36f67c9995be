"""``lrsim bench study``: the ARX part of ``lrsim analyze`` over a whole simulated study (four
subjects, 10 measurement runs each: the order table over all their measurement runs pooled
with the delay search, the fits, the frequency responses, the per-subject checks), against a
named alternative measured in the same run: the same analysis with OpenBLAS's own threads
instead of one (on a machine whose cores are busy its spinning threads cost more than they
gain on these small matrices). Target: <= 20 s on this 2-core machine. The study is simulated
once (``lrsim simulate-study``) into a temporary folder, or read from ``--data``."""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from app.commands import bench_harness as h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--subjects", default="FB,LFF,RLFF,RLFF",
                   help="the simulated subjects' pilot sets (default FB,LFF,RLFF,RLFF)")
    p.add_argument("--data", metavar="DIR", default=None,
                   help="analyse this study instead of simulating one")


def measure_study(args: argparse.Namespace) -> h.Report:
    from app.config import load_config
    from sessions import report

    cfg = load_config()
    with tempfile.TemporaryDirectory(prefix="lrsim-bench-study-") as tmp:
        data = Path(args.data) if args.data else Path(tmp) / "DATA"
        if args.data is None:  # the real command, as a user runs it
            subprocess.run([sys.executable, "-m", "app", "simulate-study", "--data", str(data),
                            "--subjects", args.subjects], check=True,
                           stdout=subprocess.DEVNULL)
        runs = report.load_study(data)
        n_meas = sum(r.is_measurement for r in runs)
        last: dict = {}

        def ours(_: int) -> None:
            last["res"] = report.analyze_runs(runs, cfg, fig6=False)

        def blas_threads(_: int) -> None:  # the same numbers, OpenBLAS left to itself
            report._analyze(runs, cfg, na=None, nb=None, nk=None, orders=range(1, 9),
                            nk_max=None, delay_order=(4, 3), w=None, rule="plateau",
                            far_pp=report.FAR_PP, fig6=False)

        res = h.measure([
            h.Case("one_thread", "analyze's ARX part (one BLAS thread)", ours),
            h.Case("blas_threads", "the same with OpenBLAS's own threads", blas_threads),
        ], args.repeats)
    order = last["res"].get("order", {}).get("chosen")
    out = {"runs": len(runs), "measurement_runs": n_meas,
           "arx_s": res.median("one_thread"), "arx_blas_threads_s": res.median("blas_threads"),
           "target_s": 20.0, "order": order,
           "nearest": {k: v.get("nearest_model") for k, v in
                       (last["res"].get("subjects") or {}).items()}}
    table = h.Table(f"ARX part of analyze, {len(runs)} runs ({n_meas} measurement), target "
                    "<= 20 s:", res, [h.Column("s", fmt=".2f")],
                    ratios=[h.Ratio("blas_threads", "one_thread",
                                    "OpenBLAS's threads vs one", "blas_threads_over_one",
                                    fmt=".2f")])
    return h.Report([table], [f"  order {order}, nearest {out['nearest']}"], out)


BENCH = h.Bench("a whole study: the ARX part of analyze vs OpenBLAS's own threads",
                measure_study, add_arguments, repeats=3)
