"""``lrsim reproduce fig8``: ARX identification of simulated data of the four pilot models
without remnant, Y_ft+ey against Eq. 19 (the paper's Fig. 8), with the VAF table.
``reproduce_fig9`` is the same study with remnant, 20 runs per model.

The paper gives no ARX orders for Figs. 8-9 (its n_a = 4, n_b = 3 came later, from the human
data of Fig. 15), and one order does not suit every model: RLFF's f_t path is ~ s^3 H_nms
and needs at least four B coefficients. So without ``--na/--nb`` each model gets its own
order, chosen on its noise-free run by the plateau rule of ``pilot_models.order`` (the
first order on the paper's path where the fit is stable and the VAF is within 0.1
percentage points of the best up to ARX(8, 8)); Fig. 9 uses the same orders, so both
figures show the same ARX structure per model. With ``--na/--nb`` every model is fitted at
that order, and where it then misses Eq. 19 the table, CSV and figure give the numbers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pilot_models.config import DEFAULT_SETS

HELP = "Fig. 8: ARX Y_ft+ey of the four models without remnant vs Eq. 19 (PNG + CSV)"
#: Figs. 8-9 are of the paper's four models (Table 1).
MODELS = tuple(DEFAULT_SETS)
#: The band and tolerance of SPEC §9 for "the ARX model follows the theory".
BAND = (0.3, 6.0)
TOL_DB, TOL_DEG = 2.5, 8.0
#: How the orders were chosen, for the CSV and the figure.
RULE_PLATEAU = "plateau rule on the noise-free run"
RULE_GIVEN = "--na/--nb"


def add_arguments(p: argparse.ArgumentParser, runs_default: int = 1) -> None:
    from app.commands.common import add_config_arg, add_force_arg

    p.add_argument("--out", required=True, metavar="DIR", help="folder for the PNG and CSVs")
    p.add_argument("--na", type=int, default=None,
                   help="ARX order of A for every model (default: chosen per model by the "
                   "plateau rule on its noise-free run)")
    p.add_argument("--nb", type=int, default=None,
                   help="ARX coefficients per B for every model (give with --na)")
    p.add_argument("--runs", type=int, default=runs_default,
                   help=f"runs per model, seeds 0..N-1 (default {runs_default})")
    p.add_argument("--no-plot", action="store_true", help="write the CSVs only")
    add_force_arg(p)
    add_config_arg(p)


def choose_orders(cfg, progress=None) -> dict:
    """Per model, the plateau rule (``pilot_models.order``) on its noise-free run:
    {model: {"na", "nb", "rule", "selection"}}."""
    from pilot_models.arx import Record
    from pilot_models.batch import simulate
    from pilot_models.order import path_orders, plateau_search
    from plant import channels as ch

    k0 = int(round(cfg.timing.measurement_start_s * cfg.timing.rate_hz))
    steps = len(path_orders())
    out = {}
    for i, model in enumerate(MODELS):
        fr = simulate(cfg, model, remnant=False)
        rec = Record(fr[:, ch.U], fr[:, ch.F_T], fr[:, ch.E_Y], start=k0, dt=cfg.timing.dt)
        tick = (lambda d, t, i=i: progress(i * steps + d, len(MODELS) * steps)) if progress \
            else None
        sel = plateau_search([rec], progress=tick).selection
        out[model] = {"na": sel.na, "nb": sel.nb, "rule": RULE_PLATEAU, "selection": sel}
    return out


def given_orders(na: int, nb: int) -> dict:
    return {m: {"na": na, "nb": nb, "rule": RULE_GIVEN, "selection": None} for m in MODELS}


def miss_note(na: int, nb: int, db: float, deg: float, n_stable: int, runs: int) -> str:
    """What a model that does not follow Eq. 19 does instead: the numbers, no reason."""
    parts = []
    if db > TOL_DB or deg > TOL_DEG:
        parts.append(f"ARX({na},{nb}) misses Eq. 19 by {db:.1f} dB / {deg:.1f} deg in "
                     f"{BAND[0]}-{BAND[1]} rad/s (tolerance {TOL_DB} dB / {TOL_DEG:g} deg)")
    if n_stable < runs:
        parts.append(f"{runs - n_stable} of {runs} ARX({na},{nb}) fits unstable")
    return "; ".join(parts)


def study(cfg, remnant: bool, seeds, orders: dict, progress=None) -> dict:
    """Per model, at its order: ARX fits of each seed's run (delay rule), Y_ft+ey, VAF, and
    the mismatch of the mean against Eq. 19 over BAND."""
    import numpy as np

    from pilot_models import theory as th
    from pilot_models.arx import NK_MAX, ArxData, choose_delays
    from pilot_models.batch import simulate
    from pilot_models.remnant import window_ratio
    from plant import channels as ch

    w = th.frequency_grid(0.1, 30.0, 150)
    band = (w >= BAND[0]) & (w <= BAND[1])
    k0 = int(round(cfg.timing.measurement_start_s * cfg.timing.rate_hz))
    out: dict = {"w": w, "models": {}, "remnant": remnant}
    total, done = len(MODELS) * len(seeds), 0
    for model in MODELS:
        na, nb = orders[model]["na"], orders[model]["nb"]
        theory = th.theory_for(cfg, w, model)
        rows, frfs = [], []
        for seed in seeds:
            fr = simulate(cfg, model, remnant=remnant, seed=seed)
            lags = (0, NK_MAX + nb - 1)
            d = ArxData(fr[:, ch.U], fr[:, ch.F_T], fr[:, ch.E_Y], start=k0, na_max=na,
                        lags_ft=lags, lags_ey=lags, dt=cfg.timing.dt)
            m = choose_delays(d, na, nb).model
            y = th.arx_responses(m, w)[2]
            frfs.append(y)
            rows.append({"model": model, "seed": seed, "na": na, "nb": nb, "nk_ft": m.nk_ft,
                         "nk_ey": m.nk_ey, "vaf": m.vaf, "stable": m.stable,
                         "var_remnant_over_var_u": window_ratio(fr, cfg)})
            done += 1
            if progress:
                progress(done, total)
        frfs = np.array(frfs)
        mean = frfs.mean(axis=0)
        db, deg = th.mismatch(mean[band], theory[band])
        n_stable = sum(r["stable"] for r in rows)
        follows = n_stable == len(rows) and db <= TOL_DB and deg <= TOL_DEG
        vafs = np.array([r["vaf"] for r in rows])
        out["models"][model] = {
            "na": na, "nb": nb, "rule": orders[model]["rule"],
            "selection": orders[model]["selection"],
            "rows": rows, "frf": frfs, "mean": mean, "theory": theory,
            "max_db": db, "max_deg": deg, "stable": n_stable, "follows": follows,
            "note": "" if follows else miss_note(na, nb, db, deg, n_stable, len(rows)),
            "vaf_mean": float(np.mean(vafs)) if np.all(np.isfinite(vafs))
            else float("-inf"),
        }
    return out


def _bar(done: int, total: int, what: str = "runs identified") -> None:
    if sys.stderr.isatty() or done in (1, total):
        sys.stderr.write(f"\r  {done}/{total} {what}")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _order_bar(done: int, total: int) -> None:
    _bar(done, total, "order fits (plateau rule, noise-free runs)")


def order_text(res: dict) -> str:
    """The orders of the figure in one line, e.g. 'FB (3,3), RFF (3,3), ... [rule]'."""
    ms = res["models"]
    rules = {ms[m]["rule"] for m in MODELS}
    orders = ", ".join(f"{m} ({ms[m]['na']},{ms[m]['nb']})" for m in MODELS)
    return f"ARX orders {orders}; {' / '.join(sorted(rules))}"


def write_csv(res: dict, out: Path, stem: str) -> list[Path]:
    import csv

    per_run = out / f"{stem}_vaf.csv"
    with per_run.open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["model", "seed", "na", "nb", "nk_ft", "nk_ey", "vaf_pct", "stable",
                     "var_remnant_over_var_u"])
        for m in MODELS:
            for r in res["models"][m]["rows"]:
                wr.writerow([m, r["seed"], r["na"], r["nb"], r["nk_ft"], r["nk_ey"],
                             f"{r['vaf']:.6g}", r["stable"], f"{r['var_remnant_over_var_u']:.4f}"])
    summary = out / f"{stem}_summary.csv"
    with summary.open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["model", "na", "nb", "order_rule", "runs", "stable_runs", "mean_vaf_pct",
                     "max_err_db_0.3_6", "max_err_deg_0.3_6", "follows_eq19", "note"])
        for m in MODELS:
            d = res["models"][m]
            wr.writerow([m, d["na"], d["nb"], d["rule"], len(d["rows"]), d["stable"],
                         f"{d['vaf_mean']:.6g}", f"{d['max_db']:.3f}", f"{d['max_deg']:.3f}",
                         d["follows"], d["note"]])
    files = [per_run, summary]
    if any(res["models"][m]["selection"] is not None for m in MODELS):
        path = out / f"{stem}_orders.csv"
        with path.open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["model", "na", "nb", "n_params", "mean_vaf_pct", "all_stable",
                         "chosen"])
            for m in MODELS:
                sel = res["models"][m]["selection"]
                for st in sel.path if sel is not None else []:
                    wr.writerow([m, st["na"], st["nb"], st["n_params"],
                                 f"{st['mean_vaf']:.6g}", st["all_stable"], st["taken"]])
        files.append(path)
    return files


def plot(res: dict, path: Path, title: str, dpi: int = 80) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from pilot_models import theory as th

    w = res["w"]
    fig, ax = plt.subplots(2, 4, figsize=(13, 6.4), sharex=True, sharey="row")
    for c, m in enumerate(MODELS):
        d = res["models"][m]
        ref = d["theory"]
        order = f"ARX({d['na']},{d['nb']})"
        for y in d["frf"] if len(d["frf"]) > 1 else []:
            ax[0, c].semilogx(w, th.magnitude_db(y), color="C0", lw=0.5, alpha=0.35)
            ax[1, c].semilogx(w, th.phase_deg(y, ref), color="C0", lw=0.5, alpha=0.35)
        label = f"{order} estimate" + (" (mean)" if len(d["frf"]) > 1 else "")
        ax[0, c].semilogx(w, th.magnitude_db(d["mean"]), color="C0", lw=2, label=label)
        ax[1, c].semilogx(w, th.phase_deg(d["mean"], ref), color="C0", lw=2)
        ax[0, c].semilogx(w, th.magnitude_db(ref), "k--", lw=1.5, label="Eq. 19")
        ax[1, c].semilogx(w, th.phase_deg(ref), "k--", lw=1.5)
        ok = d["stable"] == len(d["rows"]) and np.isfinite(d["vaf_mean"])
        vaf = f"VAF {d['vaf_mean']:.1f} %" if ok else "unstable fits"
        ax[0, c].set_title(f"{m}: {order}, {vaf}\nvs Eq. 19: {d['max_db']:.1f} dB, "
                           f"{d['max_deg']:.1f} deg", fontsize=10)
        for a in ax[:, c]:
            a.axvspan(*BAND, color="0.9", zorder=0)
            a.grid(alpha=0.3, which="both")
        if d["note"]:
            ax[1, c].text(0.03, 0.03, "\n".join(_wrap(d["note"], 34)), transform=ax[1, c]
                          .transAxes, fontsize=7, color="C3", va="bottom")
        ax[1, c].set_xlabel("w [rad/s]")
        ax[0, c].legend(fontsize=7, loc="upper left")
    ax[0, 0].set_ylabel("|Y_ft+ey| [dB]")
    ax[1, 0].set_ylabel("phase [deg]")
    ax[0, 0].set_ylim(-30, 60)
    ax[1, 0].set_ylim(-540, 270)
    rule = {res["models"][m]["rule"] for m in MODELS}
    how = ("orders per model: plateau rule on the noise-free run (first stable order within "
           "0.1 pp of the best VAF up to ARX(8,8))" if rule == {RULE_PLATEAU}
           else "orders given (--na/--nb) for every model")
    fig.suptitle(f"{title}\n{how}; grey: {BAND[0]}-{BAND[1]} rad/s, max errors over it",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _wrap(text: str, n: int) -> list[str]:
    import textwrap

    return textwrap.wrap(text, n)


def resolve_orders(args: argparse.Namespace, cfg) -> dict:
    """The orders of the study: --na/--nb for every model, or the plateau rule per model."""
    from app.errors import UsageError

    na, nb = getattr(args, "na", None), getattr(args, "nb", None)
    if (na is None) != (nb is None):
        raise UsageError("--na and --nb: give both (one order for every model) or neither "
                         "(orders chosen per model)")
    if na is not None:
        if not (1 <= na <= 12 and 1 <= nb <= 12):
            raise UsageError(f"--na {na} / --nb {nb}: must be within 1..12")
        return given_orders(na, nb)
    print("choosing ARX orders per model (plateau rule on each noise-free run) ...",
          file=sys.stderr)
    return choose_orders(cfg, _order_bar)


def run(args: argparse.Namespace, remnant: bool, stem: str, title: str,
        orders: dict | None = None) -> int:
    produce(args, remnant, stem, title, orders)
    return 0


def produce(args: argparse.Namespace, remnant: bool, stem: str, title: str,
            orders: dict | None = None) -> tuple[dict, list[Path]]:
    """The study, its table on stdout, the CSVs and the PNG: (the study, the files)."""
    from app.commands.common import config_from_args, output_dir, staged
    from app.errors import UsageError

    if not 1 <= args.runs <= 200:
        raise UsageError(f"--runs {args.runs}: must be within 1..200")
    out = output_dir(args.out)
    cfg = config_from_args(args)
    if orders is None:
        orders = resolve_orders(args, cfg)
    seeds = list(range(args.runs))
    rem = "with remnant" if remnant else "no remnant"
    print(f"{stem}: {len(seeds)} run(s) per model, {rem}", file=sys.stderr)
    res = study(cfg, remnant, seeds, orders, _bar)
    _, files = staged(args, out, lambda d: (None, _write_files(res, d, stem, title,
                                                             not args.no_plot)))
    print(f"ARX identification, {rem}; Y_ft+ey vs Eq. 19 over {BAND[0]}-{BAND[1]} rad/s "
          f"(mean of the runs)")
    print(order_text(res))
    print(f"{'model':<6} {'ARX':>6} {'runs':>4} {'stable':>6} {'mean VAF %':>11} {'max dB':>7} "
          f"{'max deg':>8}  follows Eq. 19")
    for m in MODELS:
        d = res["models"][m]
        vaf = f"{d['vaf_mean']:11.2f}" if abs(d["vaf_mean"]) < 1e6 else f"{'-inf':>11}"
        order = f"({d['na']},{d['nb']})"
        print(f"{m:<6} {order:>6} {len(d['rows']):>4} {d['stable']:>6} {vaf} "
              f"{d['max_db']:7.2f} {d['max_deg']:8.2f}  "
              f"{'yes' if d['follows'] else 'NO: ' + d['note']}")
    if remnant:
        import numpy as np

        per = {m: float(np.mean([r["var_remnant_over_var_u"] for r in res["models"][m]["rows"]]))
               for m in MODELS}
        print("var(remnant)/var(u) over the window, mean of the runs: "
              + ", ".join(f"{m} {v:.3f}" for m, v in per.items())
              + f"; mean {np.mean(list(per.values())):.3f}")
    print("wrote " + ", ".join(str(f) for f in files))
    return res, files


def _write_files(res: dict, out: Path, stem: str, title: str, with_plot: bool) -> list[Path]:
    files = write_csv(res, out, stem)
    if with_plot:
        png = out / f"{stem}.png"
        plot(res, png, title)
        files.append(png)
    return files


TITLE = "Fig. 8: ARX estimate of Y_ft+ey vs Eq. 19, no remnant"


def main(args: argparse.Namespace, orders: dict | None = None) -> int:
    return run(args, False, "fig8", TITLE, orders)
