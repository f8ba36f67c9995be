"""Bench-like comparison of the pilot-model fit's criteria on model data (``lrsim fit
--method``): per model and method, the per-run estimates' bias and spread over seeds and
the median reported standard error.

    python scripts/fit_methods.py [--seeds 10] [--duration 60] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv: list[str] | None = None) -> int:
    from app.config import load_config
    from pilot_models.fit import METHODS, compare_methods

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--models", default="FB,RFF,LFF,RLFF")
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    keys = ("K_t_y", "K_t_phi", "K_e_phi", "tau_e_phi_s", "K_e_y", "T_e_y_s", "tau_e_y_s",
            "omega_nms", "zeta_nms")

    def show(model, method, r):
        print(f"{model:5} {method:6} converged {r['converged']}/{a.seeds}, "
              f"VAF {r['vaf']:.1f} %, {r['seconds']:.0f} s")
        for k in keys:
            se = r["median_stderr"][k]
            print(f"      {k:<12} bias {r['bias'][k]:+8.3f}  spread {r['spread'][k]:7.3f}  "
                  f"median stderr {se if se is None else f'{se:7.3f}'}")
        sys.stdout.flush()

    res = compare_methods(load_config(), a.models.split(","), range(a.seeds),
                          a.methods.split(","), a.duration, progress=show)
    if a.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
