"""``lrsim reproduce fig8``: ARX identification of simulated data of the four pilot models
without remnant, Y_ft+ey against Eq. 19 (the paper's Fig. 8), with the VAF table.
``reproduce_fig9`` is the same study with remnant, 20 runs per model."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "Fig. 8: ARX Y_ft+ey of the four models without remnant vs Eq. 19 (PNG + CSV)"
MODELS = ("FB", "RFF", "LFF", "RLFF")
#: The band and tolerance of SPEC §9 for "the ARX model follows the theory".
BAND = (0.3, 6.0)
TOL_DB, TOL_DEG = 2.5, 8.0
LIMIT_NOTE = {
    "RLFF": "low-order ARX at 100 Hz cannot represent RLFF's improper f_t path "
    "(H_tphi H_ty ~ s^3)",
}


def add_arguments(p: argparse.ArgumentParser, runs_default: int = 1) -> None:
    from app.commands.common import add_config_arg

    p.add_argument("--out", required=True, metavar="DIR", help="folder for the PNG and CSVs")
    p.add_argument("--na", type=int, default=4, help="ARX order of A (default 4)")
    p.add_argument("--nb", type=int, default=3, help="ARX coefficients per B (default 3)")
    p.add_argument("--runs", type=int, default=runs_default,
                   help=f"runs per model, seeds 0..N-1 (default {runs_default})")
    p.add_argument("--no-plot", action="store_true", help="write the CSVs only")
    add_config_arg(p)


def study(cfg, remnant: bool, seeds, na: int, nb: int, progress=None) -> dict:
    """Per model: ARX fits of each seed's run (delay rule), Y_ft+ey, VAF, and the mismatch of
    the mean against Eq. 19 over BAND."""
    import numpy as np

    from pilot_models import theory as th
    from pilot_models.arx import NK_MAX, ArxData, choose_delays
    from pilot_models.batch import simulate
    from plant import channels as ch

    w = th.frequency_grid(0.1, 30.0, 150)
    band = (w >= BAND[0]) & (w <= BAND[1])
    k0 = int(round(cfg.timing.measurement_start_s * cfg.timing.rate_hz))
    out: dict = {"w": w, "models": {}}
    total, done = len(MODELS) * len(seeds), 0
    for model in MODELS:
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
            rows.append({"model": model, "seed": seed, "nk_ft": m.nk_ft, "nk_ey": m.nk_ey,
                         "vaf": m.vaf, "stable": m.stable,
                         "var_remnant_over_u": float(np.var(fr[k0:, ch.REMNANT])
                                                     / np.var(fr[k0:, ch.U]))})
            done += 1
            if progress:
                progress(done, total)
        frfs = np.array(frfs)
        mean = frfs.mean(axis=0)
        db, deg = th.mismatch(mean[band], theory[band])
        n_stable = sum(r["stable"] for r in rows)
        follows = n_stable == len(rows) and db <= TOL_DB and deg <= TOL_DEG
        note = ""
        if not follows:
            note = LIMIT_NOTE.get(model, f"the ARX({na},{nb}) estimate misses Eq. 19 by more "
                                          f"than {TOL_DB} dB / {TOL_DEG} deg in "
                                          f"{BAND[0]}-{BAND[1]} rad/s")
            if n_stable < len(rows):
                note += f"; {len(rows) - n_stable} of {len(rows)} fits unstable"
        vafs = np.array([r["vaf"] for r in rows])
        out["models"][model] = {
            "rows": rows, "frf": frfs, "mean": mean, "theory": theory,
            "max_db": db, "max_deg": deg, "stable": n_stable, "follows": follows,
            "note": note, "vaf_mean": float(np.mean(vafs)) if np.all(np.isfinite(vafs))
            else float("-inf"),
        }
    return out


def _bar(done: int, total: int) -> None:
    if sys.stderr.isatty() or done in (1, total):
        sys.stderr.write(f"\r  {done}/{total} runs identified")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def write_csv(res: dict, out: Path, stem: str) -> list[Path]:
    import csv

    per_run = out / f"{stem}_vaf.csv"
    with per_run.open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["model", "seed", "nk_ft", "nk_ey", "vaf_pct", "stable",
                     "var_remnant_over_var_u"])
        for m in MODELS:
            for r in res["models"][m]["rows"]:
                wr.writerow([m, r["seed"], r["nk_ft"], r["nk_ey"], f"{r['vaf']:.6g}",
                             r["stable"], f"{r['var_remnant_over_u']:.4f}"])
    summary = out / f"{stem}_summary.csv"
    with summary.open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["model", "runs", "stable_runs", "mean_vaf_pct", "max_err_db_0.3_6",
                     "max_err_deg_0.3_6", "follows_eq19", "note"])
        for m in MODELS:
            d = res["models"][m]
            wr.writerow([m, len(d["rows"]), d["stable"], f"{d['vaf_mean']:.6g}",
                         f"{d['max_db']:.3f}", f"{d['max_deg']:.3f}", d["follows"], d["note"]])
    return [per_run, summary]


def plot(res: dict, path: Path, title: str, dpi: int = 80) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from pilot_models import theory as th

    w = res["w"]
    fig, ax = plt.subplots(2, 4, figsize=(13, 6), sharex=True, sharey="row")
    for c, m in enumerate(MODELS):
        d = res["models"][m]
        ref = d["theory"]
        for y in d["frf"] if len(d["frf"]) > 1 else []:
            ax[0, c].semilogx(w, th.magnitude_db(y), color="C0", lw=0.5, alpha=0.35)
            ax[1, c].semilogx(w, th.phase_deg(y, ref), color="C0", lw=0.5, alpha=0.35)
        ax[0, c].semilogx(w, th.magnitude_db(d["mean"]), color="C0", lw=2, label="ARX estimate")
        ax[1, c].semilogx(w, th.phase_deg(d["mean"], ref), color="C0", lw=2)
        ax[0, c].semilogx(w, th.magnitude_db(ref), "k--", lw=1.5, label="Eq. 19")
        ax[1, c].semilogx(w, th.phase_deg(ref), "k--", lw=1.5)
        ok = d["stable"] == len(d["rows"]) and np.isfinite(d["vaf_mean"])
        ax[0, c].set_title(f"{m}: mean VAF {d['vaf_mean']:.1f} %" if ok
                           else f"{m}: unstable ARX fits")
        for a in ax[:, c]:
            a.axvspan(*BAND, color="0.9", zorder=0)
            a.grid(alpha=0.3, which="both")
        if d["note"]:
            ax[1, c].text(0.03, 0.03, "\n".join(_wrap(d["note"], 34)), transform=ax[1, c]
                          .transAxes, fontsize=7, color="C3", va="bottom")
        ax[1, c].set_xlabel("w [rad/s]")
    ax[0, 0].set_ylabel("|Y_ft+ey| [dB]")
    ax[1, 0].set_ylabel("phase [deg]")
    ax[0, 0].set_ylim(-40, 40)
    ax[1, 0].set_ylim(-540, 270)
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _wrap(text: str, n: int) -> list[str]:
    import textwrap

    return textwrap.wrap(text, n)


def run(args: argparse.Namespace, remnant: bool, stem: str, title: str) -> int:
    from app.commands.common import config_from_args, output_dir
    from app.errors import UsageError

    if not (1 <= args.na <= 12 and 1 <= args.nb <= 12):
        raise UsageError(f"--na {args.na} / --nb {args.nb}: must be within 1..12")
    if not 1 <= args.runs <= 200:
        raise UsageError(f"--runs {args.runs}: must be within 1..200")
    out = output_dir(args.out)
    cfg = config_from_args(args)
    seeds = list(range(args.runs))
    rem = "with remnant" if remnant else "no remnant"
    print(f"{stem}: ARX({args.na},{args.nb}) of {len(seeds)} run(s) per model, {rem}",
          file=sys.stderr)
    res = study(cfg, remnant, seeds, args.na, args.nb, _bar)
    files = write_csv(res, out, stem)
    print(f"ARX({args.na},{args.nb}) identification, {rem}; Y_ft+ey vs Eq. 19 over "
          f"{BAND[0]}-{BAND[1]} rad/s (mean of the runs)")
    print(f"{'model':<6} {'runs':>4} {'stable':>6} {'mean VAF %':>11} {'max dB':>7} "
          f"{'max deg':>8}  follows Eq. 19")
    for m in MODELS:
        d = res["models"][m]
        vaf = f"{d['vaf_mean']:11.2f}" if abs(d["vaf_mean"]) < 1e6 else f"{'-inf':>11}"
        print(f"{m:<6} {len(d['rows']):>4} {d['stable']:>6} {vaf} {d['max_db']:7.2f} "
              f"{d['max_deg']:8.2f}  {'yes' if d['follows'] else 'NO: ' + d['note']}")
    if remnant:
        ratio = [r["var_remnant_over_u"] for m in MODELS for r in res["models"][m]["rows"]]
        print(f"remnant variance / u variance: {min(ratio):.2f}..{max(ratio):.2f}")
    if not args.no_plot:
        png = out / f"{stem}.png"
        plot(res, png, title)
        files.append(png)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def main(args: argparse.Namespace) -> int:
    return run(args, False, "fig8", "Fig. 8: ARX estimate of Y_ft+ey vs Eq. 19, no remnant "
               "(grey: 0.3-6 rad/s band)")
