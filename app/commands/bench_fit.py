"""``lrsim bench fit``: fitting the paper's pilot model to one 60 s run (``lrsim fit``) with
the compiled kernels, against the named alternative in the same run: scipy
``least_squares`` with its own forward differences over a pure-Python simulation of the same
model, from the same start, on the same data (``pilot_models.fit.bench_fit``). Target: one
run in <= 2 s wall, start-up included: ``lrsim fit FILE`` in a fresh process on a recorded
run file is timed too (wall and CPU; the compile cache warmed by a first call), with the
machine's load beside it (the target is about a quiet machine; a shared one is not)."""

from __future__ import annotations

import argparse

from app.commands import bench_harness as h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="RLFF", help="the model pilot that flies the run (RLFF)")
    p.add_argument("--seed", type=int, default=0, help="its remnant seed (0)")
    p.add_argument("--no-startup", action="store_true",
                   help="skip timing `lrsim fit FILE` in a fresh process")


def _startup(model: str, seed: int, repeats: int) -> dict:
    """``lrsim fit FILE`` in fresh processes on a run recorded by ``lrsim headless``: the
    wall and CPU seconds (user + system of the child) of each, after a warm-up call."""
    import os
    import subprocess
    import sys
    import tempfile
    import time

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, f"{model}-{seed}.lrrun")
        subprocess.run([sys.executable, "-m", "app", "headless", "--pilot", model, "--seed",
                        str(seed), "--record", path], check=True, capture_output=True)
        cmd = [sys.executable, "-m", "app", "fit", path]
        walls, cpus = [], []
        for i in range(repeats + 1):
            before = os.times()
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            wall = time.perf_counter() - t0
            after = os.times()
            if i:  # the first call warms the compile cache
                walls.append(wall)
                cpus.append(after.children_user - before.children_user
                            + after.children_system - before.children_system)
    import statistics

    return {"wall_s": statistics.median(walls), "cpu_s": statistics.median(cpus),
            "walls_s": walls, "load_1min": os.getloadavg()[0], "cores": os.cpu_count()}


def measure_fit(args: argparse.Namespace) -> h.Report:
    from app.commands.common import check_seed
    from app.config import load_config
    from pilot_models.fit import bench_fit

    check_seed(args.seed)
    res = bench_fit(load_config(), args.model, args.seed, repeats=args.repeats,
                    alt_repeats=1)
    lines = [
        f"  one {res['samples']}-sample run of {res['model']} (seed {res['seed']}), "
        f"method {res['method']}, delays {res['delays_ticks']} ticks:",
        f"    the whole fit (scan, starts, delays, standard errors): {res['fit_s']:.2f} s "
        "in-process",
        f"    one least-squares solve, compiled kernels: {res['solve_s'] * 1e3:.0f} ms; "
        f"plain scipy over a Python simulation: {res['plain_scipy_python_s']:.2f} s "
        f"({res['ratio']:.0f}x)",
        f"    the whole fit done plainly: {res['whole_fit_plain_s']:.1f} s "
        f"({res['whole_ratio']:.0f}x); largest parameter difference "
        f"{res['whole_max_param_difference']:.2g}",
    ]
    if not args.no_startup:
        st = _startup(args.model, args.seed, args.repeats)
        res["startup"] = st
        verdict = "meets" if st["wall_s"] <= 2.0 else "MISSES"
        lines.append(
            f"    `lrsim fit FILE`, start-up included (cache warm): {st['wall_s']:.2f} s wall, "
            f"{st['cpu_s']:.2f} s CPU, median of {len(st['walls_s'])} ({verdict} the 2 s "
            f"target; load {st['load_1min']:.1f} on {st['cores']} cores)")
    return h.Report([], lines, res)


BENCH = h.Bench("the pilot-model fit of one run vs plain scipy over a Python simulation",
                measure_fit, add_arguments, repeats=3)
