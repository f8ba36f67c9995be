"""The must-show figures of issue 14 for ``lrsim fit`` (default method) on model data: per
model, 60 s runs with remnant for seeds 0..S-1 (the samples of ``lrsim headless --pilot P
--seed S``), each run fitted, and consecutive pools of seeds fitted pooled (seeds 0-4 first:
the issue's reading; further pools show whether a pool's verdict is a draw).

* pooled K_t_y, K_t_phi within +-0.1 of Table 1, tau_e_phi_s within 20 ms, K_e_phi 10 %,
  per pool;
* per parameter: the spread (std over seeds) of the per-run estimates against the median
  reported per-run standard error (target: ratio within 1/2..2), over the pool's seeds
  (the issue's literal reading) and over all S seeds; runs whose stick touches its stop
  are listed;
* per pool and toleranced parameter, the Cramer-Rao bound of the pool, estimated at the
  truth (``information_bound``: no unbiased estimator does better), with the delays known
  and unknown (the continuous-delay approximation), and the chance that an estimate that
  good lands within the tolerance: below ~95 %, the target is a draw for any estimator;
* the machine's load before and after (2 shared cores: the seconds are not a benchmark).

    python scripts/fit_targets.py [--seeds 10] [--pools 1] [--models FB,RFF,LFF,RLFF] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

KEYS = ("K_t_y", "K_t_phi", "K_e_phi", "tau_e_phi_s", "K_e_y", "T_e_y_s", "tau_e_y_s",
        "omega_nms", "zeta_nms")


def _ratio(est, ses) -> float:
    import numpy as np

    ses = [s for s in ses if s is not None]
    if len(est) < 2 or not ses:
        return float("nan")
    med = float(np.median(ses))
    return float(np.std(est, ddof=1)) / med if med > 0 else float("nan")


def main(argv: list[str] | None = None) -> int:
    from app.config import load_config
    from pilot_models.fit import (
        DEFAULT_METHOD,
        information_bound,
        model_runs,
        truth_of,
        within_chance,
    )
    from sessions.fitting import fit_files

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--pool", type=int, default=5, help="seeds a pool (5)")
    p.add_argument("--pools", type=int, default=1,
                   help="consecutive pools fitted (1: seeds 0-4 only)")
    p.add_argument("--models", default="FB,RFF,LFF,RLFF")
    p.add_argument("--method", default=DEFAULT_METHOD)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    if a.pools * a.pool > a.seeds:
        p.error(f"--pools {a.pools} of {a.pool} seeds need --seeds {a.pools * a.pool}")
    cfg = load_config()
    load0 = os.getloadavg()
    print(f"load {load0[0]:.1f} {load0[1]:.1f} {load0[2]:.1f} on {os.cpu_count()} cores")
    out: dict = {"method": a.method, "seeds": a.seeds, "pool": a.pool, "models": {},
                 "load_before": load0}
    for model in a.models.split(","):
        t0 = time.perf_counter()
        runs = model_runs(cfg, model, range(a.seeds))
        truth = truth_of(cfg, model)
        tols = {"K_t_y": 0.1, "K_t_phi": 0.1, "tau_e_phi_s": 0.02,
                "K_e_phi": 0.1 * truth["K_e_phi"]}
        res = fit_files(runs, a.method, workers=a.workers, pooled=False, na=4, nb=3)
        pools = [fit_files(runs[i * a.pool:(i + 1) * a.pool], a.method, workers=1,
                           pooled=True)["pooled"] for i in range(a.pools)]
        bounds = [information_bound(runs[i * a.pool:(i + 1) * a.pool], truth)
                  for i in range(a.pools)]
        wide = [information_bound(runs[i * a.pool:(i + 1) * a.pool], truth, delays=True)
                for i in range(a.pools)]
        rows = res["runs"]
        ok = [r for r in rows if r["converged"]]
        stops = {i: r["stop_contact"] for i, r in enumerate(rows) if r.get("stop_contact")}
        row: dict = {"truth": truth, "converged": len(ok), "seconds": time.perf_counter() - t0,
                     "pools": [{k: pl["params"][k] if pl["converged"] else None for k in KEYS}
                               for pl in pools],
                     "pools_stderr": [pl["stderr"] if pl["converged"] else None
                                      for pl in pools],
                     "pools_warnings": [pl.get("warnings") for pl in pools],
                     "per_run": {k: [r["params"][k] for r in ok] for k in KEYS},
                     "per_run_stderr": {k: [r["stderr"][k] for r in ok] for k in KEYS},
                     "stop_contact": stops, "ratio_pool": {}, "ratio_all": {},
                     "pools_bound": bounds, "pools_bound_delays_unknown": wide}
        print(f"{model}: {len(ok)}/{a.seeds} converged, {row['seconds']:.0f} s; stick at "
              f"its stop in seeds {sorted(stops) or 'none'}")
        for k in KEYS:
            est = row["per_run"][k]
            ses = row["per_run_stderr"][k]
            rp = _ratio(est[: a.pool], ses[: a.pool])
            ra = _ratio(est, ses)
            row["ratio_pool"][k], row["ratio_all"][k] = rp, ra
            tol = tols.get(k)
            cells = []
            for pv, pse in zip(row["pools"], row["pools_stderr"]):
                v = None if pv is None else pv[k]
                se = None if pse is None else pse.get(k)
                mark = ""
                if tol is not None and v is not None:
                    mark = "" if abs(v - truth[k]) <= tol + 1e-9 else "*"
                cells.append("-" if v is None else
                             f"{v:.3f}{'' if se is None else f'±{se:.3f}'}{mark}")
            print(f"  {k:<12} truth {truth[k]:7.3f}  pools {' '.join(cells)}  "
                  f"spread/se seeds 0-{a.pool - 1} {rp:5.2f}{' OUT' if not 0.5 <= rp <= 2 else ''}"
                  f", 0-{a.seeds - 1} {ra:5.2f}{' OUT' if not 0.5 <= ra <= 2 else ''}")
        for i, (bd, wd) in enumerate(zip(bounds, wide)):
            cells = [f"{k} sd "
                     + (f"{bd[k]:.3f} ({100 * within_chance(bd[k], tol):.0f} %) / "
                        if k in bd else "")
                     + f"{wd[k]:.3f} ({100 * within_chance(wd[k], tol):.0f} %)"
                     for k, tol in tols.items()
                     if k in wd]
            print(f"  pool {i} bound, delays known / unknown (chance within the tolerance): "
                  + ", ".join(cells))
        for i, ws in enumerate(row["pools_warnings"]):
            for w in ws or []:
                print(f"  pool {i} warning: {w}")
        sys.stdout.flush()
        out["models"][model] = row
    load1 = os.getloadavg()
    out["load_after"] = load1
    print(f"load {load1[0]:.1f} {load1[1]:.1f} {load1[2]:.1f} ('*': outside the tolerance)")
    if a.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
