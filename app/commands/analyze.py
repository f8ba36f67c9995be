"""``lrsim analyze DATA --out OUT``: the paper's analysis (Figs. 13-18, the Results'
comparisons) of a study, a session or any folder of runs, as a self-contained HTML page plus
JSON and CSV of every plotted number (``sessions.report``)."""

from __future__ import annotations

import argparse
import math

from app.commands.common import add_config_arg
from app.commands.identify import _nk, _order


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze",
        help="HTML report of a study (every sub-*/ses-*) or a session: Figs. 13-18 of the "
        "paper from the run files",
        description="DATA is a study folder (every sub-*/ses-* session folder in it, a "
        "subject's measurement runs pooled over its sessions), a subject's folder, a session "
        "folder or any folder of .lrrun files. Measurement runs come from session.yaml (run "
        "kinds) if the folder has one, else every complete run; runs whose timing verdict "
        "is 'invalid' (footer or session.yaml) and runs the experimenter repeated are left "
        "out and listed. A study with several protocol conditions is analysed per "
        "condition. The ARX order is chosen from all measurement runs of all subjects "
        "pooled unless --na/--nb are given: by the plateau rule (the first order on the "
        "paper's path where every fit is stable and the mean VAF is within 0.1 pp of the "
        "best: the paper's 'maximum average quality of fit'), or --rule paper (its walk, "
        "stopping at the first drop of the mean VAF); both are reported. A subject the "
        "pooled order does not represent (an unstable fit, or a mean VAF more than 2 pp "
        "below its own order's) is said so, and the nearest sets are then decided at each "
        "subject's own order. Delays per run by the delay rule unless --nk is given. For "
        "each subject: best max|e_y| "
        "against Fig. 6 at the study's disturbance, and the pilot set whose Eq. 19 is "
        "nearest to its mean Y_ft+ey over 0.3-6 rad/s (the RMS complex log ratio in dB: "
        "1 rad of phase counts as 8.69 dB).",
    )
    p.add_argument("folder", metavar="DATA",
                   help="study folder (sub-*/ses-*), subject folder, session folder or any "
                   "folder of .lrrun files")
    p.add_argument("--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--force", action="store_true",
                   help="replace files in OUT that are not an earlier lrsim report")
    p.add_argument("--rule", choices=("plateau", "paper"), default="plateau",
                   help="order rule over the pooled measurement runs (default plateau; both "
                   "are reported)")
    p.add_argument("--na", type=_order, default=None, help="fix n_a (default: order rule)")
    p.add_argument("--nb", type=_order, default=None, help="fix n_b (default: order rule)")
    p.add_argument("--nk", type=_nk, default=None, metavar="NK_FT,NK_EY",
                   help="input delays in ticks for every run (default: searched per run)")
    p.add_argument("--max-order", type=_order, default=8,
                   help="order search over n_a, n_b = 1..N (default 8)")
    p.add_argument("--no-fit", action="store_true",
                   help="skip the pilot-model fits (lrsim fit per subject: its table, "
                   "K_t figure and pilot_fit.csv); they take 1-3 s of CPU a 60 s measurement "
                   "run, on two worker processes")
    p.add_argument("--fit-workers", type=int, default=None, metavar="N",
                   help="processes for the pilot-model fits (default 2)")
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import sys

    from app.commands.common import config_from_args, print_json
    from app.errors import UsageError
    from sessions.report import (
        analyze_runs,
        check_report_folder,
        groups_of,
        load_study,
        write_report,
    )

    if (args.na is None) != (args.nb is None):
        raise UsageError("--na and --nb go together (or leave both to the order rule)")
    if args.max_order < 1:
        raise UsageError("--max-order must be at least 1")
    workers = args.fit_workers
    if workers is not None and not 1 <= workers <= 64:
        raise UsageError(f"--fit-workers {workers}: must be within 1..64")
    check_report_folder(args.out, force=args.force)  # before the analysis, not after it
    runs = load_study(args.folder)
    for r in runs:
        refused = r.refused or r.span().refused
        for note in [*r.meta.get("notes", []), r.span().note,
                     f"left out: {refused}" if refused else None]:
            if note:
                print(f"lrsim analyze: warning: {r.meta.get('path', r.name)}: {note}",
                      file=sys.stderr)
    res = analyze_runs(runs, config_from_args(args), na=args.na, nb=args.nb, nk=args.nk,
                       orders=range(1, args.max_order + 1), rule=args.rule)
    if not args.no_fit:
        from sessions.fitting import WORKERS, analysis_fits

        res["pilot_fit"] = analysis_fits(runs, res, workers=workers or WORKERS)
    paths = write_report(res, args.out, title=f"lrsim analysis of {args.folder}",
                         force=args.force)
    groups = groups_of(res)
    summary = {
        "runs": len(res["runs"]),
        "measurement_runs": len(res["measurement_runs"]),
        "left_out": len(res["left_out"]),
        "subjects": len(res["subject_ids"]),
        "conditions": {c or "": _group_summary(g) for c, g in groups},
        "files": {k: str(v) for k, v in paths.items()},
    }
    if len(groups) == 1:
        summary.update(summary["conditions"][groups[0][0] or ""])
    pf = res.get("pilot_fit")
    if pf:
        summary["pilot_fit"] = {"method": pf["method"], "workers": pf["workers"],
                                "fits": pf["fits"], "seconds": pf["seconds"],
                                "conditions": {c["condition"] or "": _fit_summary(c)
                                               for c in pf["conditions"]}}
    if args.json:
        print_json(summary)
        return 0
    print(f"{summary['subjects']} subject(s), {summary['runs']} runs, "
          f"{summary['measurement_runs']} measurement runs, {summary['left_out']} left out")
    for c, g in groups:
        if len(groups) > 1:
            print(f"condition {c}:")
        o = g.get("order")
        if o:
            print(f"  ARX n_a={o['chosen']['na']} n_b={o['chosen']['nb']} ({o['rule']}; paper's "
                  f"rule ({o['paper']['na']},{o['paper']['nb']}), plateau rule "
                  f"({o['plateau']['na']},{o['plateau']['nb']})), mean VAF "
                  f"{_mean_vaf(g)}")
            if not o["represents_all"]:
                print(f"  {o['note']}")
        f6 = g.get("fig6")
        if f6:
            print(f"  Fig. 6 at {f6['disturbance_gain_deg']:g} deg: "
                  + ", ".join(f"{m} {v:.2f} m" for m, v in f6["max_ey_m"].items()))
        for s, v in g.get("subjects", {}).items():
            near = v.get("nearest_model")
            dist = v.get("nearest_distance_db")
            print(f"  {s}: {len(v['measurement_runs'])} measurement runs, best max|e_y| "
                  f"{_m(v.get('best_max_ey_m'))}, mean VAF {_p(v.get('mean_vaf_pct'))}"
                  + (f", nearest {near} ({dist:.2f} dB, {v['decided_with']})" if near else ""))
        _print_fits(res, c)
    if pf:
        print(f"pilot-model fits ({pf['method']}): {pf['fits']} fits in {pf['seconds']:.1f} s "
              f"on {pf['workers']} worker process(es)")
    print(f"report: {paths['html']}")
    return 0


def _print_fits(res: dict, cond) -> None:
    from sessions.report import pilot_fit_subjects

    for s, f in (pilot_fit_subjects(res, cond) or {}).items():
        p = f.get("pooled")
        if p is None:
            print(f"  {s}: pilot model not fitted ({len(f.get('skipped', []))} run(s) skipped)")
        elif not p.get("converged"):
            print(f"  {s}: pilot-model fit DID NOT CONVERGE ({p.get('message')}); no estimate")
        else:
            v, se = p["params"], p["stderr"]
            print(f"  {s}: pilot model over {len(f['runs'])} run(s): K_t_y "
                  f"{v['K_t_y']:.3f} ± {se['K_t_y']:.3f}, K_t_phi {v['K_t_phi']:.3f} ± "
                  f"{se['K_t_phi']:.3f}, VAF {p['vaf']:.1f} %")


def _fit_summary(c: dict) -> dict:
    """Per subject: the pooled K_t_y, K_t_phi and their standard errors (None: no fit)."""
    out = {}
    for s, f in (c.get("subjects") or {}).items():
        p = f.get("pooled")
        ok = bool(p and p.get("converged"))
        out[s] = {"converged": ok, "runs": len(f.get("runs", [])),
                  **{k: p["params"][k] if ok else None for k in ("K_t_y", "K_t_phi")},
                  **{f"{k}_stderr": p["stderr"][k] if ok else None
                     for k in ("K_t_y", "K_t_phi")}}
    return out


def _group_summary(g: dict) -> dict:
    o = g.get("order")
    return {
        "order": o.get("chosen") if o else None,
        "vaf_mean": g.get("vaf_mean"),
        "represents_all": o.get("represents_all") if o else None,
        "nearest": {s: v.get("nearest_model") for s, v in g.get("subjects", {}).items()},
    }


def _mean_vaf(g: dict) -> str:
    """The mean VAF, or why there is none (a model whose simulated output blows up)."""
    v = g.get("vaf_mean")
    if isinstance(v, float) and math.isfinite(v):
        return f"{v:.1f} %"
    fits = g.get("fits") or []
    bad = sum(1 for f in fits if f.get("vaf") is None)
    return (f"undefined: {bad} of {len(fits)} fitted models blow up when simulated "
            "(unstable)")


def _m(v) -> str:
    return f"{v:.3f} m" if isinstance(v, float) and math.isfinite(v) else "-"


def _p(v) -> str:
    return f"{v:.1f} %" if isinstance(v, float) and math.isfinite(v) else "-"
