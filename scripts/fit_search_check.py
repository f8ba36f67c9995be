"""Does ``lrsim fit``'s delay search end in a worse minimum than a fit started at the truth
finds? Per model, 60 s runs with remnant for seeds 0..S-1, each fitted as ``lrsim fit`` does
and again from Table 1's set at the true delays (10, 25 ticks, search on); the difference
of the criteria in log-likelihood units ((N/2) ln(c_search / c_truth)): near 0 the search
found the minimum, and the spread of estimates over seeds is the data's, not the search's.

    python scripts/fit_search_check.py [--seeds 10] [--models FB,RFF,LFF,RLFF] [--json]
"""

from __future__ import annotations

import argparse
import json
import math


def main(argv: list[str] | None = None) -> int:
    from app.config import load_config
    from pilot_models import fit as F

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--models", default="FB,RFF,LFF,RLFF")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    cfg = load_config()
    out = {}
    for model in a.models.split(","):
        truth = F.truth_of(cfg, model)
        for run in F.model_runs(cfg, model, range(a.seeds)):
            got = F.fit(run)
            ref = F.fit(run, start={**run.defaults, **truth}, delays=(10, 25))
            dll = 0.5 * got.n_samples * math.log(got.cost / ref.cost)
            out[run.name] = {"dloglik": dll, "search": got.params, "truth_start": ref.params,
                             "delays": [got.delays_ticks, ref.delays_ticks]}
            print(f"{run.name:<8} {'WORSE' if dll > 1e-6 else 'ok   '} dlogL {dll:7.2f}  "
                  f"K_t_phi {got.params['K_t_phi']:.3f} vs {ref.params['K_t_phi']:.3f}  "
                  f"delays {got.delays_ticks['tau_e_y_s']},{got.delays_ticks['tau_e_phi_s']}"
                  f" vs {ref.delays_ticks['tau_e_y_s']},{ref.delays_ticks['tau_e_phi_s']}",
                  flush=True)
    if a.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
