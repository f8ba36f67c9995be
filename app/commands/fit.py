"""``lrsim fit FILE...``: the paper's pilot model fitted to recorded runs (its own parameters:
K_t_y and K_t_phi answer "does this pilot use lateral and roll feedforward, and how much").
"""

from __future__ import annotations

import argparse

from app.commands.identify import _order


def register(sub: argparse._SubParsersAction) -> None:
    from pilot_models.fit_names import DEFAULT_METHOD, METHODS, NAMES

    p = sub.add_parser(
        "fit",
        help="fit the paper's pilot model (K_t_y, K_t_phi, ...) to run files",
        description="Estimate the model pilot's parameters (SPEC §6: "
        + ", ".join(NAMES) + ") from each run's u over the measurement window, and from all "
        "runs pooled into one set. Delays are whole ticks searched on a grid, the other "
        "parameters fitted by least squares. --method pem (default): the pilot fed the "
        "recorded e_y and phi, with a noise model of the remnant (consistent in the closed "
        "loop); closed: the whole loop simulated from f_t and f_dphi (consistent, much "
        "noisier); open: the pilot fed the recorded signals, white residual (biased). "
        "Standard errors: HAC (Newey-West) sandwich; VAF (Eq. 22) of the model simulated "
        "from the measured inputs; the fitted Y_ft+ey against the ARX estimate. WARNING "
        "lines (JSON: warnings) say when the stick touches its stop (those ticks are left "
        "out), a parameter is at or near a bound, a feedforward gain trades against the "
        "delays along a flat valley (JSON: ridge), or a pool lies outside its runs.",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=".lrrun run files")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a parameter at a value (repeatable), e.g. --fix omega_nms=12 "
                   "--fix tau_e_y_s=0.1 (delays: whole ticks)")
    p.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD,
                   help=f"fit criterion (default {DEFAULT_METHOD})")
    p.add_argument("--na", type=_order, default=4, help="ARX order of A for the comparison (4)")
    p.add_argument("--nb", type=_order, default=3, help="ARX coefficients per B (3)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes the fits may use (default 2: up to 2 runs one fit at a time, "
                   "each on two cores; more runs side by side); 1: this process alone")
    p.add_argument("--json", action="store_true", help="one JSON object as the last line")
    p.set_defaults(func=main)


def _fmt(v: float | None, se: float | None, nd: int = 3) -> str:
    if v is None:
        return "-"
    s = f"{v:.{nd}f}"
    return f"{s} ± {se:.{nd}f}" if se is not None else s


def _print_row(label: str, row: dict) -> None:
    from pilot_models.fit_names import NAMES

    if not row["converged"]:
        print(f"{label}: DID NOT CONVERGE ({row['message']}); no estimate")
        _print_warnings(row)
        return
    p, se = row["params"], row["stderr"]
    print(f"{label}: VAF {row['vaf']:.1f} % (whole loop simulated: "
          f"{row['vaf_closed_loop']:.1f} %), {row['n_samples']} samples")
    for k in NAMES:
        note = " (grid)" if k in ("tau_e_y_s", "tau_e_phi_s") and k not in row["fixed"] else ""
        note = " (fixed)" if k in row["fixed"] else note
        note += " (at bound)" if k in row["at_bounds"] else ""
        print(f"    {k:<12} {_fmt(p[k], se.get(k))}{note}")
    fr = row.get("frequency") or {}
    if "mismatch_db" in fr:
        lo, hi = fr["band_rad_s"]
        na, nb = fr["arx"]["na"], fr["arx"]["nb"]
        n_bad, n_runs = fr.get("arx_unstable_runs", 0), len(fr["arx"]["runs"])
        arx_fit = (f"ARX unstable in {n_bad} of {n_runs} run(s): its curve is no estimate"
                   if n_bad else f"ARX VAF {fr['arx_vaf']:.1f} %")
        print(f"    Y_ft+ey vs ARX({na},{nb}) over {lo:g}-{hi:g} rad/s: "
              f"{fr['mismatch_db']:.1f} dB / {fr['mismatch_deg']:.1f} deg ({arx_fit}, the "
              f"model's VAF {fr['model_vaf']:.1f} %)")
        if fr.get("poorer") == "arx":
            print(f"    the ARX({na},{nb}) describes u less well than the fitted model: read "
                  "the mismatch as the ARX's as much as the model's (a larger --nb may "
                  "remove it)")
    elif "error" in fr:
        print(f"    {fr['error']}")
    _print_warnings(row)


def _print_warnings(row: dict) -> None:
    for w in row.get("warnings") or []:
        print(f"    WARNING: {w}")


def _frozen(work):
    """``work()`` with the objects of the imports (numba's typing registries, scipy:
    hundreds of thousands) frozen out of the cyclic collector, so that its full
    collections during the fit do not walk them (one took 0.05 s of a 2 s fit here);
    given back after, for an in-process caller."""
    import gc

    import scipy.optimize  # noqa: F401 - imported by the fit anyway: frozen with the rest

    gc.freeze()
    try:
        return work()
    finally:
        gc.unfreeze()


def _quick_exit() -> None:
    """The fit is done and nothing but the standard streams is open: at the interpreter's
    shutdown (atexit, before its final collections) the objects this process made -
    numba's typing registries, scipy's modules: hundreds of thousands - are frozen out of
    the cyclic collector, so those collections do not walk them (0.26 s of a 2 s ``lrsim
    fit`` here, now 0.05 s). At exit, so that a caller in the same process (a test, a
    notebook) goes on with its collector as it was; the streams are flushed all the same."""
    import atexit
    import gc

    atexit.unregister(gc.freeze)
    atexit.register(gc.freeze)


def main(args: argparse.Namespace) -> int:
    from app.commands.common import print_json
    from app.errors import UsageError
    from sessions.fitting import WORKERS, fit_files, parse_fix

    fixed = parse_fix(args.fix)
    workers = WORKERS if args.workers is None else args.workers
    if not 1 <= workers <= 64:
        raise UsageError(f"--workers {workers}: must be within 1..64")
    res = _frozen(lambda: fit_files(args.files, args.method, fixed, na=args.na, nb=args.nb,
                                    workers=workers))
    ok = all(r["converged"] for r in res["runs"]) and res["pooled"]["converged"]
    _quick_exit()
    if args.json:
        print_json(res)
        return 0 if ok else 1
    print(f"pilot model fit, method {res['method']}"
          + (f", fixed {', '.join(f'{k}={v:g}' for k, v in fixed.items())}" if fixed else "")
          + f" ({res['seconds']:.1f} s)")
    for row in res["runs"]:
        _print_row(row["file"], row)
    if len(res["runs"]) > 1:
        _print_row(f"pooled over {len(res['runs'])} runs", res["pooled"])
    return 0 if ok else 1
