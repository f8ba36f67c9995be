"""``lrsim bench identify``: ARX fitting speed against numpy.linalg.lstsq on a regressor built
sample by sample in Python, measured in the same run (medians)."""

from __future__ import annotations

import argparse
import os
import sys

from app.commands.bench_harness import (
    Bench,
    Case,
    Column,
    Ratio,
    Report,
    Table,
    measure,
    seconds,
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=int, default=40, help="runs in the order search (40)")
    p.add_argument("--alt-runs", type=int, default=2,
                   help="runs the slow alternative searches, scaled to --runs (default 2)")


def measure_identify(args: argparse.Namespace) -> Report:
    import numpy as np
    from scipy.signal import lfilter

    from app.config import load_config
    from app.errors import UsageError
    from pilot_models.arx import Record, fit_arx, fit_lstsq_loop
    from pilot_models.batch import simulate
    from pilot_models.order import order_table
    from plant import channels as ch

    if not (1 <= args.runs <= 200 and 1 <= args.alt_runs <= 200):
        raise UsageError(f"--runs {args.runs} --alt-runs {args.alt_runs}: --runs 1..200, "
                         "--alt-runs 1..200")
    cfg = load_config()
    k0 = int(round(cfg.timing.measurement_start_s * cfg.timing.rate_hz))
    print(f"simulating {args.runs} LFF runs with remnant (not timed) ...", file=sys.stderr)
    recs = []
    for seed in range(args.runs):
        fr = simulate(cfg, "LFF", remnant=True, seed=seed)
        recs.append(Record(fr[:, ch.U], fr[:, ch.F_T], fr[:, ch.E_Y], k0))
    nk = (15, 15)
    r0 = recs[0]
    n = r0.n

    def alt_fit(r, na, nb):
        theta = fit_lstsq_loop(r.u, r.f_t, r.e_y, na, nb, nk, r.start)
        a = np.r_[1.0, theta[:na]]
        bf = np.r_[np.zeros(nk[0]), theta[na:na + nb]]
        be = np.r_[np.zeros(nk[1]), theta[na + nb:]]
        with np.errstate(all="ignore"):
            u_hat = lfilter(bf, a, r.f_t) + lfilter(be, a, r.e_y)
            e = r.u[r.start:] - u_hat[r.start:]
            vaf = 100.0 * (1.0 - (e @ e) / (r.u[r.start:] @ r.u[r.start:]))
        return vaf, bool(np.all(np.abs(np.roots(a)) < 1.0))

    orders = range(1, 9)
    k = min(args.alt_runs, args.runs)

    def alt_search():
        for r in recs[:k]:
            for na in orders:
                for nb in orders:
                    alt_fit(r, na, nb)

    res = measure([
        Case("fit", "one ARX(4,3) fit (QR of the strided regressor; target <= 1 ms)",
             lambda _: fit_arx(r0.u, r0.f_t, r0.e_y, 4, 3, nk, start=k0, with_vaf=False),
             warmup=True, count=301),
        Case("fit_vaf", "   ... with the simulated VAF of Eq. 22",
             lambda _: fit_arx(r0.u, r0.f_t, r0.e_y, 4, 3, nk, start=k0), warmup=True,
             count=301),
        Case("lstsq_fit", "numpy.linalg.lstsq, regressor built in Python",
             lambda _: fit_lstsq_loop(r0.u, r0.f_t, r0.e_y, 4, 3, nk, k0), count=11),
        Case("search", f"order search, {args.runs} runs x n_a,n_b 1..8 (VAF, stability, BIC; "
             "target <= 2 s)", lambda _: order_table(recs, orders, orders, nk)),
        Case("lstsq_search", f"the same with lstsq + lfilter + np.roots (measured on {k} "
             "run(s), scaled)", lambda _: seconds(alt_search) * args.runs / k, timed=False,
             count=1),
    ], args.repeats)
    # the two ways agree (same orders, same rows)
    tab = order_table(recs[:1], [4], [3], nk)
    v_alt, _ = alt_fit(r0, 4, 3)
    agree = abs(float(tab.vaf[0, 0, 0]) - v_alt)
    title = (f"ARX identification speed ({n} samples per run, medians; OPENBLAS_NUM_THREADS="
             f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')})")
    tables = [
        Table(title, res, [Column("ms", f=lambda s: s * 1e3)],
              rows=["fit", "fit_vaf", "lstsq_fit"],
              ratios=[Ratio("lstsq_fit", "fit", "lstsq vs ARX fit", "fit_ratio")]),
        Table("", res, [Column("s")], rows=["search", "lstsq_search"],
              ratios=[Ratio("lstsq_search", "search", "lstsq vs order search", "search_ratio")]),
    ]
    out = {
        "samples": n,
        "blas_threads_env": os.environ.get("OPENBLAS_NUM_THREADS", "unset"),
        "fit_4_3_ms": res.median("fit") * 1e3,
        "fit_4_3_with_vaf_ms": res.median("fit_vaf") * 1e3,
        "lstsq_python_regressor_fit_ms": res.median("lstsq_fit") * 1e3,
        "order_search_runs": args.runs,
        "order_search_fits": args.runs * 64,
        "order_search_s": res.median("search"),
        "lstsq_python_regressor_search_s": res.median("lstsq_search"),
        "lstsq_search_measured_runs": k,
        "vaf_difference_pct": agree,
    }
    return Report(tables, [f"  VAF of ARX(4,3), both ways, differ by {agree:.2e} %"], out)


BENCH = Bench("ARX(4,3) fit and the 40-run order search vs lstsq on a Python-built regressor",
              measure_identify, add_arguments, repeats=3, max_repeats=50,
              repeats_help="repeats of the order search")
