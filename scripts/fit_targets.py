"""The must-show figures of issue 14 for ``lrsim fit`` (default method) on model data: per
model, 60 s runs with remnant for seeds 0..S-1 (the samples of ``lrsim headless --pilot P
--seed S``), each run fitted, and seeds 0-4 pooled.

* pooled K_t_y, K_t_phi within +-0.1 of Table 1, tau_e_phi_s within 20 ms, K_e_phi 10 %;
* per parameter: the spread (std over seeds) of the per-run estimates against the median
  reported per-run standard error (target: ratio within 1/2..2), and the pooled stderr
  against spread/sqrt(5).

    python scripts/fit_targets.py [--seeds 10] [--models FB,RFF,LFF,RLFF] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

KEYS = ("K_t_y", "K_t_phi", "K_e_phi", "tau_e_phi_s", "K_e_y", "T_e_y_s", "tau_e_y_s",
        "omega_nms", "zeta_nms")


def main(argv: list[str] | None = None) -> int:
    import numpy as np

    from app.config import load_config
    from pilot_models.fit import DEFAULT_METHOD, model_runs, truth_of
    from sessions.fitting import fit_files

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--pool", type=int, default=5, help="seeds 0..N-1 pooled (5)")
    p.add_argument("--models", default="FB,RFF,LFF,RLFF")
    p.add_argument("--method", default=DEFAULT_METHOD)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    cfg = load_config()
    out: dict = {"method": a.method, "seeds": a.seeds, "pool": a.pool, "models": {}}
    for model in a.models.split(","):
        t0 = time.perf_counter()
        runs = model_runs(cfg, model, range(a.seeds))
        truth = truth_of(cfg, model)
        res = fit_files(runs, a.method, workers=a.workers, pooled=False, na=4, nb=3)
        pooled = fit_files(runs[: a.pool], a.method, workers=1, pooled=True)["pooled"]
        ok = [r for r in res["runs"] if r["converged"]]
        row: dict = {"truth": truth, "converged": len(ok), "seconds": time.perf_counter() - t0,
                     "pooled": {k: pooled["params"][k] if pooled["converged"] else None
                                for k in KEYS},
                     "pooled_stderr": pooled["stderr"] if pooled["converged"] else None,
                     "per_run": {k: [r["params"][k] for r in ok] for k in KEYS},
                     "per_run_stderr": {k: [r["stderr"][k] for r in ok] for k in KEYS},
                     "ratio": {}, "pooled_ratio": {}}
        print(f"{model}: {len(ok)}/{a.seeds} converged, {row['seconds']:.0f} s")
        for k in KEYS:
            est = np.array(row["per_run"][k])
            ses = [s for s in row["per_run_stderr"][k] if s is not None]
            spread = float(est.std(ddof=1)) if len(est) > 1 else float("nan")
            med = float(np.median(ses)) if ses else float("nan")
            ratio = spread / med if med > 0 else float("nan")
            pv = row["pooled"][k]
            pse = (row["pooled_stderr"] or {}).get(k)
            pratio = spread / np.sqrt(a.pool) / pse if pse else float("nan")
            row["ratio"][k] = ratio
            row["pooled_ratio"][k] = pratio
            tol = {"K_t_y": 0.1, "K_t_phi": 0.1, "tau_e_phi_s": 0.02,
                   "K_e_phi": 0.1 * truth["K_e_phi"]}.get(k)
            verdict = ""
            if tol is not None and pv is not None:
                verdict = "ok " if abs(pv - truth[k]) <= tol + 1e-12 else "MISS"
            print(f"  {k:<12} truth {truth[k]:7.3f}  pooled {pv if pv is None else f'{pv:7.3f}'}"
                  f" ± {pse if pse is None else f'{pse:6.3f}'} {verdict:4}  runs: mean "
                  f"{est.mean():7.3f} spread {spread:6.3f} median se {med:6.3f} "
                  f"spread/se {ratio:5.2f}{'  OUT' if not 0.5 <= ratio <= 2 else ''}  "
                  f"pooled (spread/sqrt{a.pool})/se {pratio:5.2f}")
        sys.stdout.flush()
        out["models"][model] = row
    if a.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
