"""``lrsim bench fit``: fitting the paper's pilot model to one 60 s run (``lrsim fit``) with
the compiled kernels, against the named alternative in the same run: scipy
``least_squares`` with its own forward differences over a pure-Python simulation of the same
model, from the same start, on the same data (``pilot_models.fit.bench_fit``). Target: one
run in <= 2 s wall."""

from __future__ import annotations

import argparse

from app.commands import bench_harness as h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="RLFF", help="the model pilot that flies the run (RLFF)")
    p.add_argument("--seed", type=int, default=0, help="its remnant seed (0)")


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
        "(target <= 2 s)",
        f"    one least-squares solve, compiled kernels: {res['solve_s'] * 1e3:.0f} ms; "
        f"plain scipy over a Python simulation: {res['plain_scipy_python_s']:.2f} s "
        f"({res['ratio']:.0f}x)",
        f"    the whole fit done plainly: {res['whole_fit_plain_s']:.1f} s "
        f"({res['whole_ratio']:.0f}x); largest parameter difference "
        f"{res['whole_max_param_difference']:.2g}",
    ]
    return h.Report([], lines, res)


BENCH = h.Bench("the pilot-model fit of one run vs plain scipy over a Python simulation",
                measure_fit, add_arguments, repeats=3)
