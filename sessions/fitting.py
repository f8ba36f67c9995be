"""The pilot-model fit (``pilot_models.fit``) over run files and sessions: reading a run for
it, fitting many runs on both cores, a subject's measurement runs pooled, and the figure of
the feedforward gains K_t_y and K_t_phi per subject for the analysis report.

``fit_files`` is what ``lrsim fit`` prints; ``fit_subject`` and ``feedforward_figure`` are
for ``lrsim analyze`` (they read a session folder as ``sessions.report.load_folder`` does).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pilot_models.fit import (
    DEFAULT_METHOD,
    NAMES,
    FitError,
    FitResult,
    FitRun,
    arx_comparison,
    check_fixed,
    fit,
)
from plant.errors import UsageError

#: Channels the fit reads (every run file of lrsim has them).
NEEDED = ("u", "stick", "phi", "y_dot", "y_ddot", "e_y", "f_t", "f_t_dot", "f_t_ddot",
          "f_t_dddot")
#: Workers of a many-run fit (the machine's two cores).
WORKERS = 2
#: Up to this many fits (two runs and their pool) run one by one, each on two cores
#: (``pilot_models.twin``): fewer than a pool of spawned workers would repay.
SERIAL_JOBS = 3


def load_fit_run(path: str | Path) -> FitRun:
    """A run file as a ``FitRun``: its frames, window and the config of its header. Any
    problem (not a run file, channels missing) -> UsageError naming the file."""
    from sessions.runfile import read_run_file

    p = Path(path)
    run = read_run_file(p)
    missing = [c for c in NEEDED if c not in run.channels]
    if missing:
        raise UsageError(f"{p}: the run file has no {', '.join(missing)} channel")
    cfg = run.config
    frames = run.frames()
    for a, b in run.bad_ticks:  # ticks a damaged file does not vouch for
        frames[a:b] = np.nan
    from plant import channels as ch
    from sessions.intact import intact_span

    span = intact_span([frames[:, ch.INDEX[c]] for c in NEEDED], run.measurement_start_tick,
                       run.rate_hz, single=True)  # the loop is simulated: one stretch
    if span.refused:
        raise UsageError(f"{p}: {span.refused}")
    if span.note:
        import sys

        print(f"lrsim fit: warning: {p}: {span.note}", file=sys.stderr)
    lo, first, hi = span.longest()
    return FitRun.from_frames(frames[lo:hi], cfg, name=str(p), start=first - lo)


def parse_fix(items: Sequence[str]) -> dict[str, float]:
    """``--fix NAME=VALUE`` items -> {name: value}; bad ones -> UsageError (one line)."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--fix {item}: expected NAME=VALUE, e.g. omega_nms=12")
        if name not in NAMES:
            raise UsageError(f"--fix {name}: not a parameter of the pilot model "
                             f"({', '.join(NAMES)})")
        try:
            float(value)
        except ValueError:
            raise UsageError(f"--fix {item}: {value.strip()!r} is not a number") from None
        out[name] = value
    return check_fixed(out)


def _fit_one(job: tuple) -> tuple[dict | None, str | None]:
    """A worker's job: (FitRun or list of FitRuns to pool, method, fixed, na, nb[,
    parallel]) -> (JSON row, None) or (None, the reason it cannot be fitted)."""
    src, method, fixed, na, nb, *rest = job
    parallel = bool(rest and rest[0])
    runs = list(src) if isinstance(src, (list, tuple)) else [src]
    try:
        res = fit(runs, method, fixed, parallel=parallel)
        return result_row(res, runs, na, nb), None
    except FitError as exc:
        return None, str(exc)


def result_row(res: FitResult, runs: Sequence[FitRun], na: int = 4, nb: int = 3) -> dict:
    """A fit as a JSON row, with its Y_ft+ey against ARX(na, nb) if it converged."""
    row = res.to_dict()
    row["file"] = runs[0].name if len(runs) == 1 else None
    if res.converged:
        try:
            row["frequency"] = arx_comparison(res, runs, na, nb)
        except (ValueError, np.linalg.LinAlgError) as exc:
            row["frequency"] = {"error": f"no ARX estimate: {exc}"}
    return row


def _load_checked(paths: Sequence[str | Path | FitRun], fixed: Mapping[str, float]
                  ) -> list[FitRun]:
    from pilot_models.fit import check_run

    runs = [p if isinstance(p, FitRun) else load_fit_run(p) for p in paths]
    for r in runs:
        check_run(r)
        check_fixed(dict(fixed), r.dt)
    return runs


def _jobs(runs: list[FitRun], method: str, fixed: dict, na: int, nb: int,
          pooled: bool) -> list[tuple]:
    jobs = [(r, method, fixed, na, nb) for r in runs]
    if pooled and len(runs) > 1:
        jobs.append((runs, method, fixed, na, nb))
    return jobs


def _assemble(runs: list[FitRun], rows: list[tuple[dict | None, str | None]],
              method: str, fixed: dict, pooled: bool) -> dict:
    out: dict = {"method": method, "runs": [], "fixed": fixed}
    for _row, err in rows:
        if err is not None:
            raise FitError(err)
    out["runs"] = [row for row, _ in rows[: len(runs)]]
    if pooled:
        out["pooled"] = dict(rows[-1][0] if len(runs) > 1 else out["runs"][0])
        out["pooled"]["file"] = None
        out["pooled"]["n_runs"] = len(runs)
        if len(runs) > 1:
            outside = outside_runs(out["pooled"], out["runs"])
            out["pooled"]["outside_runs"] = sorted(outside)
            out["pooled"]["warnings"] = list(out["pooled"].get("warnings") or []) + \
                outside_warning(outside, sum(1 for r in out["runs"] if r.get("converged")))
    return out


def outside_runs(pooled: Mapping, runs: Sequence[Mapping]) -> dict[str, str]:
    """Each parameter whose pooled estimate lies outside the range of its converged runs'
    own estimates by more than its standard error (a pooled least-squares estimate is a
    matrix-weighted mean of the runs', which may fall a little outside their range along
    a correlated direction), with the numbers (a pool of runs that agree should land among them; one
    outside, as S01's K_t_phi 0.58 against runs -0.12..0.17, marks a ridge the pool
    resolved differently from every run, or a local minimum). Fixed parameters and
    fewer than two converged runs: nothing to compare."""
    if not pooled.get("converged") or not pooled.get("params"):
        return {}
    own = [r["params"] for r in runs if r.get("converged") and r.get("params")]
    if len(own) < 2:
        return {}
    out = {}
    for k in NAMES:
        if k in (pooled.get("fixed") or []):
            continue
        v = pooled["params"][k]
        lo, hi = min(p[k] for p in own), max(p[k] for p in own)
        se = (pooled.get("stderr") or {}).get(k) or 0.0
        if not lo - se - 1e-9 <= v <= hi + se + 1e-9:
            out[k] = f"{k} {v:.3f} ± {se:.3f} (runs {lo:.3f}..{hi:.3f})" if se else \
                f"{k} {v:.3f} (runs {lo:.3f}..{hi:.3f})"
    return out


def outside_warning(outside: Mapping[str, str], n_runs: int) -> list[str]:
    """The one warning of ``outside_runs``' parameters (none: no warning)."""
    if not outside:
        return []
    return [f"pooled estimates outside their {n_runs} runs' own estimates: "
            + ", ".join(outside.values()) + ": a ridge the pool resolves differently from "
            "each run, runs that are not of one pilot, or a local minimum; do not read the "
            "pool as their summary"]


def fit_files(paths: Sequence[str | Path | FitRun], method: str = DEFAULT_METHOD,
              fixed: Mapping[str, float] | None = None, *, na: int = 4, nb: int = 3,
              workers: int = 1, pooled: bool = True) -> dict:
    """Each run fitted on its own and, if ``pooled``, all of them into one parameter set,
    the fits spread over ``workers`` processes. Every file is read and checked before any
    fit (a bad one: UsageError). Returns {"method", "runs": [...], "pooled": {...},
    "fixed", "seconds"}."""
    t0 = time.perf_counter()
    fixed = dict(fixed or {})
    runs = _load_checked(paths, fixed)
    if not runs:
        raise UsageError("no run files given")
    rows = _map(_jobs(runs, method, fixed, na, nb, pooled), workers)
    out = _assemble(runs, rows, method, fixed, pooled)
    out["seconds"] = time.perf_counter() - t0
    return out


def _map(jobs: list[tuple], workers: int) -> list[tuple[dict | None, str | None]]:
    if workers <= 1 or len(jobs) <= SERIAL_JOBS:
        # one fit at a time; with a second worker allowed, each fit shares its independent
        # solves with a forked twin of this process (pilot_models.twin), which starts in
        # no time where a spawned worker first pays ~1 s of imports and kernel loads
        return [_fit_one((*j, workers > 1)) for j in jobs]
    # each worker fits with one BLAS thread (pilot_models.fit); spawn keeps numba and
    # the BLAS pools of the parent out of the children. The largest jobs (pools) first.
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    order = sorted(range(len(jobs)), key=lambda i: -_size(jobs[i][0]))
    ctx = mp.get_context("spawn")
    out: list = [None] * len(jobs)
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as ex:
        futs = {i: ex.submit(_fit_one, jobs[i]) for i in order}
        for i, f in futs.items():
            out[i] = f.result()
    return out


def _size(src) -> int:
    return len(src) if isinstance(src, (list, tuple)) else 1


# ----------------------------------------------------------------------------- subjects


def subject_name(folder: Path) -> str:
    """The subject of a session folder: session.yaml's ``subject``, else ``sub-<ID>`` of
    the path, else the folder's name."""
    from sessions.session import read_sidecar

    try:
        doc = read_sidecar(folder)
    except Exception:  # noqa: BLE001 - a missing or odd sidecar only loses the name
        doc = None
    if isinstance(doc, dict):
        for key in ("subject", "subject_id"):
            if isinstance(doc.get(key), str) and doc[key]:
                return doc[key]
    for part in reversed(folder.resolve().parts):
        if part.startswith("sub-"):
            return part[4:]
    return folder.name


def _fittable(signals, fixed: Mapping[str, float]) -> tuple[list[FitRun], list]:
    """The measurement runs among ``signals`` (``sessions.report.RunSignals``: complete,
    of kind "measurement", not left out, as ``lrsim analyze`` counts them) that can be
    fitted, read again as FitRuns from their files, and the skipped ones with the reason."""
    from pilot_models.fit import check_run

    runs: list[FitRun] = []
    skipped: list[dict] = []
    for s in signals:
        if not s.is_measurement:
            continue
        try:
            r = load_fit_run(s.meta["path"])
            check_run(r)
        except UsageError as exc:  # a FitError, or a file the fit cannot use (a gap that
            # leaves its simulated loop too short a stretch): that run is skipped, said why
            skipped.append({"file": s.name, "reason": str(exc)})
            continue
        try:
            check_fixed(dict(fixed), r.dt)
        except FitError as exc:
            skipped.append({"file": s.name, "reason": str(exc)})
            continue
        runs.append(r)
    return runs, skipped


def _subject_runs(folder: Path, fixed: Mapping[str, float]) -> tuple[list[FitRun], list]:
    """The measurement runs of a session folder that can be fitted, and the skipped."""
    from sessions.report import load_folder

    return _fittable(load_folder(folder), fixed)


def _fit_sets(sets: Sequence[tuple[list[FitRun], list]], method: str, fixed: dict,
              workers: int, na: int, nb: int) -> list[dict]:
    """Each set of runs fitted run by run and pooled, every fit in one pool of ``workers``
    processes: [{"runs", "pooled", "skipped"}] in the order of ``sets``."""
    jobs: list[tuple] = []
    spans = []
    for runs, _skipped in sets:
        js = _jobs(runs, method, fixed, na, nb, pooled=True) if runs else []
        spans.append((len(jobs), len(js)))
        jobs.extend(js)
    rows = _map(jobs, workers)
    out = []
    for (runs, skipped), (k, m) in zip(sets, spans):
        res: dict = {"runs": [], "pooled": None, "skipped": skipped}
        if runs:
            part = _assemble(runs, rows[k:k + m], method, fixed, pooled=True)
            res["runs"], res["pooled"] = part["runs"], part["pooled"]
        out.append(res)
    return out


def fit_subject(folder: str | Path, method: str = DEFAULT_METHOD,
                fixed: Mapping[str, float] | None = None, *, workers: int = 1,
                na: int = 4, nb: int = 3) -> dict:
    """Every measurement run of a session folder (complete runs of kind "measurement" that
    are not left out, as ``lrsim analyze`` counts them) fitted on its own and pooled into
    the subject's parameter set. Runs that cannot be fitted (too short, stick at its
    stop) are listed under ``skipped`` with the reason. Returns {"subject", "folder",
    "runs", "pooled", "skipped", "seconds"}; "pooled" is None when no run could be fitted."""
    return fit_subjects([folder], method, fixed, workers=workers, na=na, nb=nb)[0]


def fit_subjects(folders: Sequence[str | Path], method: str = DEFAULT_METHOD,
                 fixed: Mapping[str, float] | None = None, *, workers: int = WORKERS,
                 na: int = 4, nb: int = 3) -> list[dict]:
    """``fit_subject`` of each folder, every run's and every pool's fit in one pool of
    ``workers`` processes (pools first: they take longest)."""
    t0 = time.perf_counter()
    fixed = dict(fixed or {})
    dirs = [Path(f) for f in folders]
    fits = _fit_sets([_subject_runs(d, fixed) for d in dirs], method, fixed, workers, na, nb)
    seconds = time.perf_counter() - t0
    return [{"subject": subject_name(d), "folder": str(d), **res, "seconds": seconds}
            for d, res in zip(dirs, fits)]


def analysis_fits(signals, res: Mapping, method: str = DEFAULT_METHOD, *,
                  workers: int = WORKERS, na: int = 4, nb: int = 3) -> dict:
    """The pilot-model fits of ``lrsim analyze``: for each analysed condition of ``res``
    (``sessions.report.analyze_runs`` of ``signals``), each subject's measurement runs
    (those of the condition's ``measurement_runs``) fitted one by one and pooled into the
    subject's set, all on ``workers`` processes. Returns {"method", "workers", "seconds",
    "conditions": [{"condition", "subjects": {id: {"runs", "pooled", "skipped"}}}]} in
    ``groups_of(res)``'s order."""
    from sessions.report import _subject_of, groups_of

    t0 = time.perf_counter()
    keys: list[tuple[str | None, str]] = []
    sets = []
    for cond, g in groups_of(res):
        names = set(g.get("measurement_runs", []))
        for sid in g.get("subjects", {}):
            mine = [r for r in signals if r.name in names and _subject_of(r) == sid]
            keys.append((cond, sid))
            sets.append(_fittable(mine, {}))
    fits = _fit_sets(sets, method, {}, workers, na, nb)
    out: dict = {"method": method, "workers": workers, "conditions": []}
    for cond, _g in groups_of(res):
        subs = {sid: f for (c, sid), f in zip(keys, fits) if c == cond}
        out["conditions"].append({"condition": cond, "subjects": subs})
    out["seconds"] = time.perf_counter() - t0
    out["fits"] = len([1 for f in fits for _ in f["runs"]]) + sum(
        1 for f in fits if len(f["runs"]) > 1)
    return out


def parameter_flags(row: Mapping) -> dict[str, str]:
    """The parameters of fit ``row`` a warning concerns, each with why: at (or within a
    standard error of) a bound of the search, a pool outside its runs' own estimates, or a
    ridge with the delays. The one rule for the report's table and the feedforward figure."""
    out = {k: "at (or within a standard error of) the bound of its search range: not an "
           "estimate" for k in row.get("at_bounds") or []}
    for k in row.get("outside_runs") or []:
        out[k] = (out[k] + "; " if k in out else "") + "outside its runs' own estimates"
    for w in row.get("warnings") or []:
        k = w.split(" ", 1)[0]
        if k in NAMES and "trades against the delays" in w:
            out[k] = (out[k] + "; " if k in out else "") + \
                "trades against the delays: these data do not separate them"
    return out


def flagged(row: Mapping, key: str) -> bool:
    """Whether a warning of fit ``row`` concerns parameter ``key`` (``parameter_flags``)."""
    return key in parameter_flags(row)


def feedforward_figure(subjects: Sequence[Mapping] | Mapping[str, Mapping], z: float = 1.96):
    """K_t_y and K_t_phi per subject (the pooled fit of each subject's measurement runs)
    with +-z standard errors, and each run's estimate as a small dot; dashed lines at
    Table 1's values 0 and 1.
    ``subjects``: ``fit_subject`` results, or a mapping name -> result. A subject whose fit
    did not converge is drawn as a grey cross at 0 with "n.c." and no error bar; an
    estimate a warning concerns (``flagged``) is drawn hollow with a "!"."""
    import matplotlib

    matplotlib.use("Agg")
    from sessions.report import subplots

    items = list(subjects.items()) if isinstance(subjects, Mapping) else \
        [(s.get("subject", f"S{i + 1}"), s) for i, s in enumerate(subjects)]
    fig, axes = subplots(1, 2, figsize=(9, 3.8), sharex=True)
    x = np.arange(len(items))
    for ax, key, label in ((axes[0], "K_t_y", "K_t_y (lateral feedforward)"),
                           (axes[1], "K_t_phi", "K_t_phi (roll feedforward)")):
        for lvl in (0.0, 1.0):
            ax.axhline(lvl, color="0.7", lw=1, ls="--", zorder=0)
        for i, (_name, res) in enumerate(items):
            pooled = res.get("pooled") if isinstance(res, Mapping) else None
            for row in (res.get("runs") or []) if isinstance(res, Mapping) else []:
                p = row.get("params") if row.get("converged") else None
                if p is not None:
                    ax.plot(i + 0.18, p[key], ".", color="C0", alpha=0.35, ms=4)
            ok = pooled is not None and pooled.get("converged") and pooled.get("params")
            if ok:
                v = pooled["params"][key]
                se = (pooled.get("stderr") or {}).get(key)
                err = z * se if se is not None and math.isfinite(se) else None
                doubt = flagged(pooled, key)
                ax.errorbar(i, v, yerr=err, fmt="o", color="C3", capsize=4, ms=6,
                            mfc="none" if doubt else "C3")
                if doubt:  # a warning concerns this estimate: hollow, with a "!"
                    ax.annotate("!", (i, v), textcoords="offset points", xytext=(6, 2),
                                fontsize=10, color="C3", fontweight="bold")
            else:
                ax.plot(i, 0.0, "x", color="0.5", ms=8)
                ax.annotate("n.c.", (i, 0.0), textcoords="offset points", xytext=(4, 4),
                            fontsize=7, color="0.4")
        ax.set_title(label, fontsize=10)
        ax.set_xticks(x, [str(n) for n, _ in items])
        ax.set_xlabel("subject")
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylabel(f"gain (pooled fit, ±{z:g} s.e.; dots: runs)")
    fig.suptitle("Feedforward gains of the fitted pilot model per subject", fontsize=11)
    fig.tight_layout()
    return fig


__all__ = [
    "NEEDED", "WORKERS", "analysis_fits", "feedforward_figure", "fit_files", "fit_subject",
    "fit_subjects", "flagged", "load_fit_run", "outside_runs", "outside_warning",
    "parameter_flags", "parse_fix", "result_row", "subject_name",
]
