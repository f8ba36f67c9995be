"""``lrsim bench identify``: ARX fitting speed against numpy.linalg.lstsq on a regressor built
sample by sample in Python, measured in the same run (medians)."""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

HELP = "ARX(4,3) fit and the 40-run order search vs lstsq on a Python-built regressor"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=int, default=40, help="runs in the order search (40)")
    p.add_argument("--repeats", type=int, default=3, help="repeats of the order search (3)")
    p.add_argument("--alt-runs", type=int, default=2,
                   help="runs the slow alternative searches, scaled to --runs (default 2)")
    p.add_argument("--json", action="store_true", help="one JSON object as the last line")


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main(args: argparse.Namespace) -> int:
    import numpy as np
    from scipy.signal import lfilter

    from app.commands.common import print_json
    from app.config import load_config
    from app.errors import UsageError
    from pilot_models.arx import Record, fit_arx, fit_lstsq_loop
    from pilot_models.batch import simulate
    from pilot_models.order import order_table
    from plant import channels as ch

    if not (1 <= args.runs <= 200 and 1 <= args.repeats <= 50 and 1 <= args.alt_runs):
        raise UsageError("--runs 1..200, --repeats 1..50, --alt-runs >= 1")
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
    fit_arx(r0.u, r0.f_t, r0.e_y, 4, 3, nk, start=k0)  # warm-up (numba, LAPACK)

    one_fit = _median_time(lambda: fit_arx(r0.u, r0.f_t, r0.e_y, 4, 3, nk, start=k0,
                                           with_vaf=False), 301)
    one_fit_vaf = _median_time(lambda: fit_arx(r0.u, r0.f_t, r0.e_y, 4, 3, nk, start=k0), 301)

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

    alt_one = _median_time(lambda: fit_lstsq_loop(r0.u, r0.f_t, r0.e_y, 4, 3, nk, k0), 11)
    orders = range(1, 9)
    search = _median_time(lambda: order_table(recs, orders, orders, nk), args.repeats)
    k = min(args.alt_runs, args.runs)

    def alt_search():
        for r in recs[:k]:
            for na in orders:
                for nb in orders:
                    alt_fit(r, na, nb)

    alt_search_t = _median_time(alt_search, 1) * args.runs / k
    # the two ways agree (same orders, same rows)
    tab = order_table(recs[:1], [4], [3], nk)
    v_alt, _ = alt_fit(r0, 4, 3)
    agree = abs(float(tab.vaf[0, 0, 0]) - v_alt)
    res = {
        "samples": n,
        "blas_threads_env": os.environ.get("OPENBLAS_NUM_THREADS", "unset"),
        "fit_4_3_ms": one_fit * 1e3,
        "fit_4_3_with_vaf_ms": one_fit_vaf * 1e3,
        "lstsq_python_regressor_fit_ms": alt_one * 1e3,
        "fit_ratio": alt_one / one_fit,
        "order_search_runs": args.runs,
        "order_search_fits": args.runs * 64,
        "order_search_s": search,
        "lstsq_python_regressor_search_s": alt_search_t,
        "lstsq_search_measured_runs": k,
        "search_ratio": alt_search_t / search,
        "vaf_difference_pct": agree,
    }
    print(f"ARX identification speed ({n} samples per run, medians; OPENBLAS_NUM_THREADS="
          f"{res['blas_threads_env']})")
    print(f"  one ARX(4,3) fit (QR of the strided regressor)  {res['fit_4_3_ms']:8.3f} ms "
          f"(target <= 1 ms)")
    print(f"     ... with the simulated VAF of Eq. 22          {res['fit_4_3_with_vaf_ms']:8.3f} "
          "ms")
    print(f"  numpy.linalg.lstsq, regressor built in Python    "
          f"{res['lstsq_python_regressor_fit_ms']:8.3f} ms   ratio {res['fit_ratio']:.0f}x")
    print(f"  order search, {args.runs} runs x n_a,n_b 1..8 (VAF, stability, BIC) "
          f"{search:8.3f} s (target <= 2 s)")
    print(f"  the same with lstsq + lfilter + np.roots         {alt_search_t:8.3f} s   "
          f"ratio {res['search_ratio']:.0f}x  (measured on {k} run(s), scaled)")
    print(f"  VAF of ARX(4,3), both ways, differ by {agree:.2e} %")
    if args.json:
        print_json(res)
    return 0
