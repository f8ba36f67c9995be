"""The paper's analysis of a folder of runs (Figs. 13-18) as one self-contained HTML page,
with every plotted number also in JSON and CSV.

``analyze_runs`` computes the numbers from plain arrays (``RunSignals``), ``make_figures`` draws
them (matplotlib, Agg) from those numbers only, and ``write_report`` embeds the figures as
base64 PNG in an HTML file that needs no network. ``load_run`` reads a ``.lrrun`` file through
the sessions reader (``sessions.runfile.read_run``) into a ``RunSignals``.
"""

from __future__ import annotations

import base64
import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from plant.errors import UsageError
from plant.measures import window_measures
from sessions.config import Config

REQUIRED = ("u", "f_t", "e_y")


@dataclass
class RunSignals:
    """One run's signals and what the analysis needs to know about it."""

    name: str
    t: np.ndarray
    u: np.ndarray
    f_t: np.ndarray
    e_y: np.ndarray
    rate_hz: float = 100.0
    start: int = 500  # first tick of the measurement window
    complete: bool = True
    kind: str = "measurement"  # or "training"
    number: int | None = None
    meta: dict = field(default_factory=dict)

    @property
    def window(self) -> slice:
        return slice(self.start, self.u.shape[0])

    def record(self):
        from pilot_models.arx import Record

        return Record(self.u, self.f_t, self.e_y, self.start, 1.0 / self.rate_hz)


def load_run(path: str | Path) -> RunSignals:
    """A run file as ``RunSignals`` via the sessions reader (torn files give what they
    hold, ``complete`` false); any problem -> UsageError naming the file."""
    p = Path(path)
    if not p.is_file():
        raise UsageError(f"{p}: no such run file")
    from sessions.runfile import read_run

    try:
        run = read_run(p)
    except UsageError:
        raise
    except Exception as exc:  # keep any reader failure to one line
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UsageError(f"{p}: not a readable run file: {msg}") from None
    chans = getattr(run, "channels", None) or {}
    missing = [c for c in REQUIRED if c not in chans]
    if missing:
        raise UsageError(f"{p}: run file has no {', '.join(missing)} channel")
    rate = float(run.rate_hz)
    start = run.measurement_start_tick
    u = np.asarray(chans["u"], dtype=np.float64)
    t = np.asarray(chans["t"], dtype=np.float64) if "t" in chans else np.arange(u.size) / rate
    info = getattr(run, "run", None)
    info = info if isinstance(info, dict) else {}
    number = info.get("run")
    kind = info.get("kind")
    return RunSignals(
        name=p.name, t=t, u=u,
        f_t=np.asarray(chans["f_t"], dtype=np.float64),
        e_y=np.asarray(chans["e_y"], dtype=np.float64),
        rate_hz=rate, start=start, complete=bool(run.complete),
        kind=kind if kind in ("training", "measurement") else "measurement",
        number=number if isinstance(number, int) and not isinstance(number, bool) else None,
        meta={"run": info, "path": str(p), "notes": list(getattr(run, "notes", []) or []),
              "pilot_sets": _recorded_sets(run.header)},
    )


def _recorded_sets(header: dict) -> dict:
    """The pilot sets a run's header config holds (a set a user's YAML defined is there)."""
    try:
        sets = header["config"]["pilot"]["sets"]
    except (KeyError, TypeError):
        return {}
    return sets if isinstance(sets, dict) else {}


def with_recorded_sets(cfg: Config, runs: Sequence[RunSignals]) -> Config:
    """``cfg`` with every pilot set the runs were recorded with added (the config's own win
    on a name clash): the report draws the theory of every set, built-in or user-defined."""
    import dataclasses

    from pilot_models.config import FeedforwardSet

    sets = dict(cfg.pilot.sets)
    for r in runs:
        for name, v in (r.meta.get("pilot_sets") or {}).items():
            if name in sets or not isinstance(v, dict):
                continue
            try:
                sets[name] = FeedforwardSet(float(v["K_t_y"]), float(v["K_t_phi"]))
            except (KeyError, TypeError, ValueError):
                continue
    return dataclasses.replace(cfg, pilot=dataclasses.replace(cfg.pilot, sets=sets))


def check_fit_length(run: RunSignals, n_params: int, max_lag: int) -> None:
    if run.start < max_lag:
        raise UsageError(f"{run.name}: delays/orders reach {max_lag} ticks before the window")
    if run.u.shape[0] - run.start <= 2 * n_params + 10:
        raise UsageError(
            f"{run.name}: only {max(run.u.shape[0] - run.start, 0)} samples in the measurement "
            f"window, too few to fit {n_params} parameters"
        )


# ----------------------------------------------------------------------------- session


def session_kinds(folder: Path) -> dict[str | int, str]:
    """Run kinds from ``session.yaml``: its ``runs`` list, each entry naming its file
    (``file``/``path``/``name``) or its run number (``run``) and its ``kind``."""
    from sessions.session import read_sidecar

    doc = read_sidecar(folder)
    runs = doc.get("runs") if isinstance(doc, dict) else None
    out: dict[str | int, str] = {}
    for entry in runs if isinstance(runs, list) else []:
        if not isinstance(entry, dict) or not isinstance(entry.get("kind"), str):
            continue
        name = entry.get("file") or entry.get("path") or entry.get("name")
        if isinstance(name, str):
            out[Path(name).name] = entry["kind"]
        elif isinstance(entry.get("run"), int) and not isinstance(entry.get("run"), bool):
            out[entry["run"]] = entry["kind"]
    return out


def load_folder(folder: str | Path) -> list[RunSignals]:
    """Every .lrrun file of a folder (sorted by name), kinds from session.yaml if present,
    else every complete run counts as a measurement run."""
    d = Path(folder)
    if not d.is_dir():
        raise UsageError(f"{d}: no such folder")
    files = sorted(d.glob("*.lrrun"))
    if not files:
        raise UsageError(f"{d}: no .lrrun files")
    kinds = session_kinds(d)
    runs = []
    for i, f in enumerate(files):
        r = load_run(f)
        r.number = r.number if r.number is not None else i + 1
        # session.yaml decides; without it every complete run is a measurement run
        r.kind = kinds.get(f.name, kinds.get(r.number, "training")) if kinds else "measurement"
        r.kind = r.kind if r.complete else f"{r.kind} (incomplete)"
        runs.append(r)
    return runs


# ----------------------------------------------------------------------------- numbers


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def analyze_runs(
    runs: Sequence[RunSignals],
    cfg: Config | None = None,
    *,
    na: int | None = None,
    nb: int | None = None,
    nk: tuple[int, int] | None = None,
    orders: Sequence[int] = range(1, 9),
    nk_max: int | None = None,
    delay_order: tuple[int, int] = (4, 3),
    w: np.ndarray | None = None,
) -> dict:
    """Every number of the report. Measurement runs are the complete runs of kind
    "measurement"; the ARX order is the paper rule's over them unless na/nb are given;
    delays per run by the delay rule at ``delay_order`` unless ``nk`` is given."""
    from pilot_models import order as od
    from pilot_models import theory as th
    from pilot_models.arx import NK_MAX, fit_arx

    cfg = cfg or Config()
    nk_max = NK_MAX if nk_max is None else nk_max
    w = th.frequency_grid(0.1, 30.0, 120) if w is None else np.asarray(w)
    rows = []
    for r in runs:
        m = window_measures(r.e_y[r.window], 0)
        rows.append({
            "name": r.name, "number": r.number, "kind": r.kind, "complete": r.complete,
            "measurement": r.complete and r.kind == "measurement",
            "rms_ey_m": m["rms_ey_m"], "max_ey_m": m["max_ey_m"],
        })
    meas = [r for r, row in zip(runs, rows) if row["measurement"]]
    out: dict[str, Any] = {"runs": rows, "measurement_runs": [r.name for r in meas]}
    out["onsets_s"] = list(cfg.target.onsets_s)
    if not meas:
        return out
    n = min(r.u.shape[0] for r in meas)
    k0 = meas[0].start
    t = meas[0].t[k0:n]
    traces = np.array([r.e_y[k0:n] for r in meas])
    out["fig14"] = {
        "t": t.tolist(),
        "e_y": {r.name: tr.tolist() for r, tr in zip(meas, traces)},
        "mean": traces.mean(axis=0).tolist(),
    }
    recs = [r.record() for r in meas]
    table = od.order_table(recs, orders, orders, nk, delay_order=delay_order, nk_max=nk_max)
    paper = od.paper_rule(table)
    strict = od.paper_rule(table, strict=True)
    bic = od.bic_rule(table)
    if na is None or nb is None:
        na, nb = paper.na, paper.nb
    out["order"] = {
        "table": table.to_dict(), "paper": paper.to_dict(), "paper_strict": strict.to_dict(),
        "bic": bic.to_dict(), "chosen": {"na": na, "nb": nb},
    }
    fits = []
    frf = []
    for r, (kf, ke) in zip(meas, table.nk):
        m = fit_arx(r.u, r.f_t, r.e_y, na, nb, (kf, ke), start=r.start, dt=1.0 / r.rate_hz)
        d = m.to_dict()
        d["name"] = r.name
        d["vaf"] = _finite(m.vaf)
        fits.append(d)
        frf.append(th.arx_responses(m, w)[2])
    frf = np.array(frf)
    mean = frf.mean(axis=0)
    cfg = with_recorded_sets(cfg, runs)
    theory = {mdl: th.theory_for(cfg, w, mdl) for mdl in cfg.pilot.sets}
    ref = theory.get("FB", mean)
    out["fits"] = fits
    out["vaf_mean"] = float(np.mean([f["vaf"] if f["vaf"] is not None else -np.inf
                                     for f in fits]))
    out["frf"] = {
        "w": w.tolist(),
        "runs": {
            r.name: {"mag_db": th.magnitude_db(h).tolist(),
                     "phase_deg": th.phase_deg(h, ref).tolist()}
            for r, h in zip(meas, frf)
        },
        "mean": {"mag_db": th.magnitude_db(mean).tolist(),
                 "phase_deg": th.phase_deg(mean, ref).tolist(),
                 "how": "complex mean of the runs' Y_ft+ey"},
        "theory": {k: {"mag_db": th.magnitude_db(v).tolist(),
                       "phase_deg": th.phase_deg(v, ref).tolist()}
                   for k, v in theory.items()},
    }
    return out


# ----------------------------------------------------------------------------- figures


def make_figures(res: dict) -> dict:
    """Figures 13-18 drawn from ``res`` alone (what they plot is what the JSON holds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = {}
    runs = res["runs"]
    x = np.arange(1, len(runs) + 1)
    meas = np.array([r["measurement"] for r in runs], bool)
    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for a, key, label in ((ax[0], "rms_ey_m", "RMS(e_y) [m]"), (ax[1], "max_ey_m",
                                                                   "max|e_y| [m]")):
        y = np.array([r[key] for r in runs], float)
        a.plot(x, y, "o-", color="0.5", label="all runs")
        a.plot(x[meas], y[meas], "o", color="C0", label="measurement runs")
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("run")
    ax[0].set_title("Fig. 13: performance per run (measurement window)")
    figs["fig13"] = fig

    if "fig14" in res:
        f14 = res["fig14"]
        fig, a = plt.subplots(figsize=(8, 3.5))
        t = np.array(f14["t"])
        for name, tr in f14["e_y"].items():
            a.plot(t, tr, color="C0", lw=0.6, alpha=0.5, gid=name)
        a.plot(t, f14["mean"], color="k", lw=2, label="mean", gid="mean")
        for o in res["onsets_s"]:
            a.axvline(o, color="g", ls="--")
        a.set_xlabel("t [s]")
        a.set_ylabel("e_y [m]")
        a.set_title("Fig. 14: e_y of the measurement runs and their mean (onsets dashed)")
        a.grid(alpha=0.3)
        figs["fig14"] = fig

    if "order" in res:
        o = res["order"]
        path = o["paper"]["path"]
        tab = o["table"]
        fig, a = plt.subplots(figsize=(8, 3.5))
        na_v, nb_v = tab["na_values"], tab["nb_values"]
        px = [s["n_params"] for s in path]
        vaf = np.array(tab["vaf"])
        for r in range(vaf.shape[0]):
            ys = [vaf[r, na_v.index(s["na"]), nb_v.index(s["nb"])] for s in path]
            a.plot(px, np.clip(ys, -50, 100), color="C0", lw=0.6, alpha=0.5)
        a.plot(px, np.clip([s["mean_vaf"] for s in path], -50, 100), "ko-", lw=2,
               label="mean over runs", gid="mean")
        ch = o["chosen"]
        a.axvline(ch["na"] + 2 * ch["nb"], color="C3", ls=":", label="chosen order")
        a.set_title(f"Fig. 15: VAF along the order path (chosen n_a={ch['na']}, "
                    f"n_b={ch['nb']}; below -50 % clipped)")
        a.set_xlabel("free parameters n_a + 2 n_b")
        a.set_ylabel("VAF [%]")
        a.set_ylim(-50, 100)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
        figs["fig15"] = fig

    if "fits" in res:
        fig, a = plt.subplots(figsize=(8, 3))
        v = [f["vaf"] if f["vaf"] is not None else np.nan for f in res["fits"]]
        a.bar(np.arange(1, len(v) + 1), v, color="C0")
        a.axhline(res["vaf_mean"], color="k", label=f"mean {res['vaf_mean']:.1f} %")
        a.set_xlabel("measurement run")
        a.set_ylabel("VAF [%]")
        a.set_title("Fig. 16: VAF per measurement run (simulated ARX output, Eq. 22)")
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
        figs["fig16"] = fig

        fr = res["frf"]
        w = np.array(fr["w"])
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for name, d in fr["runs"].items():
            ax[0].semilogx(w, d["mag_db"], color="C0", lw=0.6, alpha=0.5, gid=name)
            ax[1].semilogx(w, d["phase_deg"], color="C0", lw=0.6, alpha=0.5, gid=name)
        ax[0].semilogx(w, fr["mean"]["mag_db"], "k", lw=2, label="mean", gid="mean")
        ax[1].semilogx(w, fr["mean"]["phase_deg"], "k", lw=2, gid="mean")
        ax[0].set_title("Fig. 17: Y_ft+ey of each measurement run and the mean")
        _bode_labels(ax)
        ax[0].legend(fontsize=8)
        figs["fig17"] = fig

        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        ax[0].semilogx(w, fr["mean"]["mag_db"], "k", lw=2, label="measured (mean)", gid="mean")
        ax[1].semilogx(w, fr["mean"]["phase_deg"], "k", lw=2, gid="mean")
        for i, (k, d) in enumerate(fr["theory"].items()):
            ax[0].semilogx(w, d["mag_db"], color=f"C{i + 1}", ls="--", label=f"theory {k}",
                           gid=k)
            ax[1].semilogx(w, d["phase_deg"], color=f"C{i + 1}", ls="--", gid=k)
        ax[0].set_title("Fig. 18: mean Y_ft+ey against Eq. 19 for the four models")
        _bode_labels(ax)
        ax[0].legend(fontsize=8)
        figs["fig18"] = fig
    return figs


def _bode_labels(ax) -> None:
    ax[0].set_ylabel("|Y_ft+ey| [dB]")
    ax[1].set_ylabel("phase [deg]")
    ax[1].set_xlabel("w [rad/s]")
    for a in ax:
        a.grid(alpha=0.3, which="both")


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _clean(obj: Any) -> Any:
    from sessions.files import json_safe

    return json_safe(obj)


def write_report(res: dict, out: str | Path, title: str = "lrsim analysis") -> dict[str, Path]:
    """report.html (figures inline), analysis.json and CSV files in folder ``out``."""
    import html

    import matplotlib.pyplot as plt

    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    figs = make_figures(res)
    paths = {"json": d / "analysis.json", "html": d / "report.html"}
    paths["json"].write_text(json.dumps(_clean(res)), encoding="utf-8")
    paths["runs_csv"] = d / "runs.csv"
    fits = {f["name"]: f for f in res.get("fits", [])}
    with paths["runs_csv"].open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["run", "name", "kind", "complete", "measurement", "rms_ey_m", "max_ey_m",
                     "na", "nb", "nk_ft", "nk_ey", "vaf_pct", "stable"])
        for i, r in enumerate(res["runs"], 1):
            f = fits.get(r["name"], {})
            wr.writerow([r["number"] or i, r["name"], r["kind"], r["complete"],
                         r["measurement"], r["rms_ey_m"], r["max_ey_m"], f.get("na"),
                         f.get("nb"), f.get("nk_ft"), f.get("nk_ey"), f.get("vaf"),
                         f.get("stable")])
    if "fig14" in res:
        paths["ey_csv"] = d / "fig14_e_y.csv"
        f14 = res["fig14"]
        names = list(f14["e_y"])
        with paths["ey_csv"].open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["t_s", *names, "mean"])
            cols = [f14["t"], *[f14["e_y"][n] for n in names], f14["mean"]]
            wr.writerows(zip(*cols))
    if "order" in res:
        paths["order_csv"] = d / "fig15_orders.csv"
        tab = res["order"]["table"]
        with paths["order_csv"].open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["na", "nb", "n_params", "mean_vaf_pct", "all_stable", "on_path",
                         "taken"])
            path = {(s["na"], s["nb"]): s for s in res["order"]["paper"]["path"]}
            for i, na in enumerate(tab["na_values"]):
                for j, nb in enumerate(tab["nb_values"]):
                    s = path.get((na, nb))
                    st = all(tab["stable"][r][i][j] for r in range(len(tab["stable"])))
                    wr.writerow([na, nb, tab["n_params"][i][j], tab["mean_vaf"][i][j], st,
                                 s is not None, bool(s and s["taken"])])
    if "frf" in res:
        paths["frf_csv"] = d / "fig17_18_frf.csv"
        fr = res["frf"]
        series = [(f"{n} {q}", v[q]) for n, v in fr["runs"].items() for q in ("mag_db",
                                                                              "phase_deg")]
        series += [(f"mean {q}", fr["mean"][q]) for q in ("mag_db", "phase_deg")]
        series += [(f"theory {k} {q}", v[q]) for k, v in fr["theory"].items()
                   for q in ("mag_db", "phase_deg")]
        with paths["frf_csv"].open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["w_rad_s", *[s[0] for s in series]])
            wr.writerows(zip(fr["w"], *[s[1] for s in series]))
    parts = [f"<h1>{html.escape(title)}</h1>",
             f"<p>{len(res['runs'])} runs, {len(res['measurement_runs'])} measurement runs. "
             "Numbers: analysis.json and the CSV files beside this page.</p>"]
    if "order" in res:
        o = res["order"]
        parts.append(
            f"<p>ARX order: n_a={o['chosen']['na']}, n_b={o['chosen']['nb']} (paper rule "
            f"{o['paper']['na']},{o['paper']['nb']}; literal reading "
            f"{o['paper_strict']['na']},{o['paper_strict']['nb']}; BIC {o['bic']['na']},"
            f"{o['bic']['nb']}). Mean VAF {res['vaf_mean']:.1f} %.</p>")
    for name, fig in figs.items():
        parts.append(f'<figure id="{name}"><img alt="{name}" '
                     f'src="data:image/png;base64,{_png(fig)}"></figure>')
        plt.close(fig)
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>"
            f"{html.escape(title)}</title><style>body{{font-family:sans-serif;max-width:"
            "900px;margin:auto}} img{max-width:100%}</style></head><body>"
            + "\n".join(parts) + "</body></html>")
    paths["html"].write_text(page, encoding="utf-8")
    return paths
