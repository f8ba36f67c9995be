"""The paper's analysis of the runs of a study (Figs. 13-18 and the Results' comparisons) as
one self-contained HTML page, with every plotted number also in JSON and CSV.

A study is a folder of subjects and sessions, ``DATA/sub-<ID>/ses-<NN>/`` (the layout of
``sessions.session``); one session folder, or any folder of run files, is a study of one
subject. ``load_study`` reads every run (``load_run``, through the sessions reader), with its
subject, session, kind, condition and timing verdict from the folder names, ``session.yaml``
and the run's header and footer. ``analyze_runs`` computes the numbers from those arrays
(``RunSignals``), ``make_figures`` draws them (matplotlib, Agg) from the numbers only, and
``write_report`` embeds the figures as base64 PNG in an HTML file that needs no network.

What counts (``RunSignals.left_out``): a measurement run is a complete run of kind
"measurement" that is not left out; a run is left out when its timing verdict (the footer's
``timing.verdict`` or its ``session.yaml`` entry's ``verdict``) is "invalid" (either place
saying so is enough; "degraded" runs count), or when the experimenter
repeated it (``excluded`` in ``session.yaml``: the session's counts leave it out too). Left-out
runs are listed, drawn as crosses in Fig. 13, and used nowhere else.

The numbers, per protocol condition (a study with more than one condition is analysed one
condition at a time; with one, the keys sit at the top of the result as they always have):

* Fig. 13: RMS(e_y) and max|e_y| of every run of every subject (all conditions).
* Fig. 14: e_y of each subject's measurement runs (all its sessions pooled) and their mean.
* Fig. 15: the ARX order, chosen from all measurement runs of all subjects pooled, by ours,
  the plateau rule (the default: the first order on the paper's path where every run is
  stable and the mean VAF is within ``PLATEAU_PP`` of the best, i.e. the paper's "maximum
  average quality of fit"; as ``reproduce fig8`` uses it, but on the same table of fits as
  the paper's rule: delays per run by the delay rule at ``delay_order``, held for every
  order), and by the paper's walk (``pilot_models.order.paper_rule``: raise the order while
  the mean VAF rises). Both are reported. The walk is the paper's procedure but stops early
  on erratic low orders: on 16 runs of simulated FB, LFF, RLFF, RLFF subjects it stopped at
  ARX(2, 1) with a mean VAF of -1 %, where the plateau rule found ARX(5, 4) at 85 %.
* Fig. 16: VAF (Eq. 22) of every measurement run at the chosen order, per subject.
* Fig. 17: Y_ft+ey of each subject's runs and their complex mean; Fig. 18: every subject's
  mean against Eq. 19 of every pilot set (the config's and those the measurement runs were
  recorded with).
* Each subject's best max|e_y| next to Fig. 6 (the batch kernel, no remnant) at the
  condition's disturbance, and the paper's Results (0.58, 0.95, 0.81, 0.76 m at 4 deg).
* Each subject's nearest pilot set: the set whose Eq. 19 is nearest to the subject's mean
  estimate over ``BAND`` by ``model_distance`` (magnitude and phase both count, see there).
  Whether the pooled order represents every subject is checked first: it does not when one
  of a subject's fits is unstable at it, or the subject's mean VAF there is more than
  ``FAR_PP`` percentage points below the mean VAF at the subject's own order (the plateau
  rule on its runs alone); then the nearest set is decided with every subject at its own
  order, and the report says so with the numbers.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pilot_models.blas import one_blas_thread
from plant.errors import UsageError
from plant.measures import window_measures
from sessions.config import Config

REQUIRED = ("u", "f_t", "e_y")
#: The frequency band of Eq. 19 comparisons (SPEC section 9, as ``reproduce fig8``).
BAND = (0.3, 6.0)
#: A subject whose mean VAF at the pooled order is more than this many percentage points
#: below its mean VAF at its own order is not represented by the pooled order.
FAR_PP = 2.0
#: Phase counts as magnitude in ``model_distance``: 1 rad of phase error = 1 neper of
#: magnitude error = 20/ln(10) = 8.686 dB (so 6.6 deg counts as 1 dB).
NEPER_DB = 20.0 / math.log(10.0)
#: Subject code for runs whose folder and header name none.
NO_SUBJECT = "-"
#: The paper's Results: each subject's best max(e_y) (m) at K_dphi = 4 deg, and Fig. 6 there.
PAPER_BEST_MAX_EY = (0.58, 0.95, 0.81, 0.76)
PAPER_FIG6_AT_4 = {"FB": 3.0, "RLFF": 0.28}
#: The report's figures: at this resolution a 9 in wide figure fills the page (900 px).
PNG_DPI = 100
#: A timing verdict that leaves a run out.
INVALID = "invalid"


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
    subject: str = ""  # pseudonymous code; "" when neither folder nor header names one
    session: int | None = None
    condition: str = ""  # the protocol condition it was flown in ("" if none recorded)
    verdict: str | None = None  # the timing verdict, None when none was recorded
    excluded: bool = False  # repeated by the experimenter (session.yaml)
    disturbance_gain: float | None = None  # K_dphi (deg) of the run's recorded config
    refused: str | None = None  # why the run cannot be identified at all (its window)

    @property
    def window(self) -> slice:
        return slice(self.start, self.u.shape[0])

    def span(self, lag: int = 0):
        """The samples identification uses (``sessions.intact``): all of them unless some
        are not finite; refused if one of u, f_t, e_y does not move in them."""
        import dataclasses

        from sessions.intact import intact_span

        s = intact_span([self.u, self.f_t, self.e_y], self.start, self.rate_hz, lag=lag)
        if not s.refused and s.used:
            for name in ("f_t", "e_y", "u"):
                x = np.concatenate([getattr(self, name)[a:b] for _, a, b in s.pieces])
                if np.all(x == x[0]):
                    return dataclasses.replace(s, refused=(
                        f"{name} is constant ({x[0]:g}) over the measurement window: nothing "
                        "to identify" + (" (no reposition in it)" if name == "f_t" else "")))
        return s

    def fit_signals(self, lag: int = 0):
        """(u, f_t, e_y, first row, rows kept or None) of the fit: the intact pieces of
        the run joined (``sessions.intact.Span.join``)."""
        (u, f_t, e_y), first, rows = self.span(lag).join(self.u, self.f_t, self.e_y)
        return u, f_t, e_y, first, rows

    @property
    def left_out(self) -> str | None:
        """Why the run is left out of everything but the list of left-out runs (and the
        crosses of Fig. 13), or None."""
        refused = self.refused or self.span().refused
        if refused:
            return refused
        if isinstance(self.verdict, str) and self.verdict.strip().lower() == INVALID:
            return "timing verdict invalid"
        if self.excluded:
            return "excluded by the experimenter (repeated)"
        return None

    @property
    def is_measurement(self) -> bool:
        return self.complete and self.kind == "measurement" and self.left_out is None

    def record(self):
        from pilot_models.arx import Record

        u, f_t, e_y, first, rows = self.fit_signals()
        return Record(u, f_t, e_y, first, 1.0 / self.rate_hz, rows)


def _str(v: Any) -> str | None:
    return v if isinstance(v, str) else None


def _int(v: Any) -> int | None:
    return v if isinstance(v, int) and not isinstance(v, bool) else None


def _verdict_of(timing: Any) -> str | None:
    """``timing.verdict`` of a footer or a session.yaml entry, if it is there."""
    return _str(timing.get("verdict")) if isinstance(timing, dict) else None


def load_run(path: str | Path) -> RunSignals:
    """A run file as ``RunSignals`` via the sessions reader (torn files give what they
    hold, ``complete`` false); any problem -> UsageError naming the file."""
    from sessions.runfile import read_run_file

    p = Path(path)
    run = read_run_file(p)
    chans = getattr(run, "channels", None) or {}
    missing = [c for c in REQUIRED if c not in chans]
    if missing:
        raise UsageError(f"{p}: run file has no {', '.join(missing)} channel")
    rate = float(run.rate_hz)
    start = run.measurement_start_tick
    u = np.asarray(chans["u"], dtype=np.float64)
    refused = None
    if run.header_damaged and "measurement_start_tick" not in run.run:
        refused = ("the header is damaged and no measurement_start event survives: the "
                   "measurement window is unknown")
    elif start > u.size:
        refused = (f"the measurement starts at tick {start}, beyond the run's {u.size} "
                   "ticks: no window")
        start = u.size
    t = np.asarray(chans["t"], dtype=np.float64) if "t" in chans else np.arange(u.size) / rate
    info = getattr(run, "run", None)
    info = info if isinstance(info, dict) else {}
    number = info.get("run")
    kind = info.get("kind")
    footer = run.footer if isinstance(run.footer, dict) else {}
    return RunSignals(
        name=p.name, t=t, u=u,
        f_t=np.asarray(chans["f_t"], dtype=np.float64),
        e_y=np.asarray(chans["e_y"], dtype=np.float64),
        rate_hz=rate, start=start, complete=bool(run.complete),
        kind=kind if kind in ("training", "measurement") else "measurement",
        number=_int(number),
        meta={"run": info, "path": str(p), "notes": list(getattr(run, "notes", []) or []),
              "pilot_sets": _recorded_sets(run.header)},
        subject=_str(info.get("subject")) or "",
        session=_int(info.get("session")),
        condition=_str(info.get("condition")) or "",
        verdict=_verdict_of(footer.get("timing")),
        disturbance_gain=_recorded_gain(run.header),
        refused=refused,
    )


def _recorded_sets(header: dict) -> dict:
    """The pilot sets a run's header config holds (a set a user's YAML defined is there)."""
    try:
        sets = header["config"]["pilot"]["sets"]
    except (KeyError, TypeError):
        return {}
    return sets if isinstance(sets, dict) else {}


def _recorded_gain(header: dict) -> float | None:
    try:
        g = header["config"]["disturbance"]["gain"]
    except (KeyError, TypeError):
        return None
    ok = isinstance(g, (int, float)) and not isinstance(g, bool) and math.isfinite(g)
    return float(g) if ok else None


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
    """A run that cannot be fitted (its window refused, lags reaching before the run, too
    few samples) -> UsageError naming it."""
    s = run.span(max_lag)
    if run.refused or s.refused:
        raise UsageError(f"{run.name}: {run.refused or s.refused}")
    lo, first, _ = s.pieces[0]
    if first - lo < max_lag:
        raise UsageError(f"{run.name}: delays/orders reach {max_lag} ticks before the window")
    if s.used <= 2 * n_params + 10:
        raise UsageError(
            f"{run.name}: only {s.used} samples in the measurement "
            f"window, too few to fit {n_params} parameters"
        )


# ----------------------------------------------------------------------------- session


def _sidecar_entries(folder: Path) -> dict[str | int, dict]:
    """The ``runs`` entries of a folder's ``session.yaml``, by file name (``file``/``path``/
    ``name``) and by run number (``run``)."""
    from sessions.session import read_sidecar

    doc = read_sidecar(folder)
    runs = doc.get("runs") if isinstance(doc, dict) else None
    out: dict[str | int, dict] = {}
    for entry in runs if isinstance(runs, list) else []:
        if not isinstance(entry, dict):
            continue
        name = entry.get("file") or entry.get("path") or entry.get("name")
        if isinstance(name, str):
            out[Path(name).name] = entry
        elif _int(entry.get("run")) is not None:
            out[entry["run"]] = entry
    return out


def session_kinds(folder: Path) -> dict[str | int, str]:
    """Run kinds from ``session.yaml``: its ``runs`` list, each entry naming its file
    (``file``/``path``/``name``) or its run number (``run``) and its ``kind``."""
    return {k: e["kind"] for k, e in _sidecar_entries(folder).items()
            if isinstance(e.get("kind"), str)}


_SUB_RE = re.compile(r"sub-([A-Za-z0-9]{1,16})")
_SES_RE = re.compile(r"ses-(\d{1,4})")


def load_folder(folder: str | Path) -> list[RunSignals]:
    """Every .lrrun file of a folder (sorted by name), kinds from session.yaml if present,
    else every complete run counts as a measurement run. Subject and session come from the
    folder's names (``sub-<ID>/ses-<NN>``), else from the runs' headers; a sidecar entry's
    ``excluded``, ``condition`` and ``timing.verdict`` (or ``verdict``) are read too."""
    d = Path(folder)
    if not d.is_dir():
        raise UsageError(f"{d}: no such folder")
    files = sorted(d.glob("*.lrrun"))
    if not files:
        raise UsageError(f"{d}: no .lrrun files")
    entries = _sidecar_entries(d)
    kinds = {k: e["kind"] for k, e in entries.items() if isinstance(e.get("kind"), str)}
    sub = _SUB_RE.fullmatch(d.parent.name)
    ses = _SES_RE.fullmatch(d.name)
    runs = []
    for i, f in enumerate(files):
        r = load_run(f)
        r.number = r.number if r.number is not None else i + 1
        # session.yaml decides; without it every complete run is a measurement run
        r.kind = kinds.get(f.name, kinds.get(r.number, "training")) if kinds else "measurement"
        r.kind = r.kind if r.complete else f"{r.kind} (incomplete)"
        entry = entries.get(f.name, entries.get(r.number, {}))
        if sub:
            r.subject = sub.group(1)
        if ses:
            r.session = int(ses.group(1))
        r.condition = _str(entry.get("condition")) or r.condition
        r.excluded = bool(entry.get("excluded"))
        side = _verdict_of(entry.get("timing")) or _str(entry.get("verdict"))
        if side is not None and (r.verdict is None or side.lower() == INVALID):
            r.verdict = side  # either place saying "invalid" leaves the run out
        runs.append(r)
    return runs


def study_folders(data: str | Path) -> list[Path]:
    """The session folders of a study: ``data`` itself when it holds run files (one session,
    or any folder of runs), else every ``sub-*/ses-*`` (or, in a subject's folder, every
    ``ses-*``) that holds run files, sorted."""
    d = Path(data)
    if not d.is_dir():
        raise UsageError(f"{d}: no such folder")
    if any(d.glob("*.lrrun")):
        return [d]
    pattern = "ses-*" if _SUB_RE.fullmatch(d.name) else "sub-*/ses-*"
    found = sorted(p for p in d.glob(pattern) if p.is_dir() and any(p.glob("*.lrrun")))
    if not found:
        raise UsageError(f"{d}: no .lrrun files here and no {pattern} session folders "
                         "with run files")
    return found


def load_study(data: str | Path) -> list[RunSignals]:
    """Every run of every session folder of ``data`` (``study_folders``), by subject, session
    and run number. Run names are file names, or paths relative to ``data`` where two
    folders hold files of the same name."""
    root = Path(data)
    folders = study_folders(root)
    runs = [r for f in folders for r in load_folder(f)]
    names = [r.name for r in runs]
    if len(set(names)) < len(names):
        for r in runs:
            if names.count(r.name) > 1:
                r.name = Path(r.meta["path"]).relative_to(root).as_posix()
    if len(folders) > 1:
        runs.sort(key=lambda r: (r.subject, r.session or 0, r.number or 0, r.name))
    return runs


# ----------------------------------------------------------------------------- numbers


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _mean(values: Sequence[float]) -> float:
    """Mean that is -inf when any value is not finite (a blown-up VAF stays visible)."""
    v = np.asarray(list(values), dtype=float)
    return float(np.mean(v)) if v.size and np.all(np.isfinite(v)) else float("-inf")


def model_distance(estimate: np.ndarray, theory: np.ndarray, w: np.ndarray,
                   band: tuple[float, float] = BAND) -> dict[str, float]:
    """How far a frequency response is from another over ``band`` (log-spaced ``w``):

        D = 20/ln(10) * sqrt(mean_w( ln|Y/Y_th|^2 + angle(Y/Y_th)^2 ))   [dB]

    the RMS over the band of the complex log ratio, in dB: a magnitude error of x dB and a
    phase error of x * 6.6 deg count the same (1 rad of phase = 1 neper = 8.686 dB). The
    phase of the ratio is unwrapped along w and taken within +-180 deg at the band's lowest
    frequency. Also given: the magnitude part alone (RMS dB) and the phase part alone (RMS
    deg), whose squares (phase in dB-equivalents) add up to D^2."""
    w = np.asarray(w, dtype=float)
    sel = (w >= band[0]) & (w <= band[1])
    ratio = np.asarray(estimate)[sel] / np.asarray(theory)[sel]
    if not sel.any() or not np.all(np.isfinite(ratio)) or np.any(ratio == 0):
        return {"d_db": math.inf, "rms_db": math.inf, "rms_deg": math.inf}
    ln_mag = np.log(np.abs(ratio))
    ph = np.unwrap(np.angle(ratio))
    ph = ph - 2.0 * np.pi * np.round(ph[0] / (2.0 * np.pi))
    return {
        "d_db": float(NEPER_DB * np.sqrt(np.mean(ln_mag**2 + ph**2))),
        "rms_db": float(NEPER_DB * np.sqrt(np.mean(ln_mag**2))),
        "rms_deg": float(np.degrees(np.sqrt(np.mean(ph**2)))),
    }


def nearest_set(distances: dict[str, dict[str, float]]) -> str | None:
    """The set of smallest ``d_db`` (None if there is none or none is finite)."""
    ok = {k: v["d_db"] for k, v in distances.items() if math.isfinite(v["d_db"])}
    return min(ok, key=ok.get) if ok else None


def plateau_on_table(table, tol_pp: float | None = None):
    """The plateau rule (``pilot_models.order.plateau_rule``) on an order table: along the
    paper's path, the first order where every run's model is stable and the mean VAF is
    within ``tol_pp`` (default PLATEAU_PP) of the best mean VAF of any such order; if no
    order is stable for every run, the highest mean VAF. Delays are the table's."""
    from pilot_models import order as od

    tol = od.PLATEAU_PP if tol_pp is None else tol_pp
    mean = table.mean_vaf
    ok = table.all_stable & np.isfinite(mean)
    seq = od.order_path(table)
    good = [c for c in seq if ok[c]]
    if good:
        best = max(mean[c] for c in good)
        pick = next(c for c in good if mean[c] >= best - tol)
    else:
        pick = max(seq, key=lambda c: mean[c])
    path = [{"na": int(table.na_values[i]), "nb": int(table.nb_values[j]),
             "n_params": int(table.n_params[i, j]), "mean_vaf": float(mean[i, j]),
             "all_stable": bool(ok[i, j]), "taken": (i, j) == pick} for i, j in seq]
    return od.Selection("plateau", int(table.na_values[pick[0]]),
                        int(table.nb_values[pick[1]]), path)


def _table_rows(table, rows: Sequence[int]):
    """The order table of some of its runs."""
    from pilot_models.order import OrderTable

    idx = list(rows)
    return OrderTable(table.na_values, table.nb_values, [table.nk[i] for i in idx],
                      table.vaf[idx], table.stable[idx], table.bic[idx], table.n_samples[idx])


def fig6_values(cfg: Config, gain: float, sets: Sequence[str]) -> dict[str, float]:
    """Fig. 6 at one disturbance level: max|e_y| (m) over the measurement window of each
    set's model pilot without remnant (the batch kernel, as ``reproduce fig6``)."""
    from pilot_models.batch import metrics, simulate

    return {m: float(metrics(simulate(cfg, m, remnant=False, gain=gain), cfg)["max_ey_m"])
            for m in sets}


def _subject_of(r: RunSignals) -> str:
    return r.subject or NO_SUBJECT


def _ordered(values) -> list:
    out: list = []
    for v in values:
        if v not in out:
            out.append(v)
    return out


def _row(r: RunSignals) -> dict:
    m = window_measures(r.e_y[r.window], 0, finite_only=True)
    return {
        "name": r.name, "number": r.number, "kind": r.kind, "complete": r.complete,
        "measurement": r.is_measurement,
        "rms_ey_m": m["rms_ey_m"], "max_ey_m": m["max_ey_m"],
        "subject": _subject_of(r), "session": r.session, "condition": r.condition,
        "verdict": r.verdict, "left_out": r.left_out,
        "input": _input_of(r),
        "fit_note": r.span().note,
    }


def _input_of(r: RunSignals) -> str:
    info = r.meta.get("run") or {}
    src = info.get("input")
    if src == "model":
        return f"model {info.get('pilot')}"
    return src if isinstance(src, str) else ""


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
    rule: str = "plateau",
    far_pp: float = FAR_PP,
    fig6: bool = True,
) -> dict:
    """Every number of the report (module docstring). Measurement runs are the complete,
    not left-out runs of kind "measurement"; the ARX order is ``rule``'s ("paper" or
    "plateau") over all of them pooled unless na/nb are given; delays per run by the delay
    rule at ``delay_order`` unless ``nk`` is given. With more than one condition among the
    measurement runs, each condition's numbers are in ``conditions[name]``; with one, at the
    top (and ``conditions`` lists its name)."""
    if rule not in ("paper", "plateau"):
        raise ValueError(f"rule {rule!r}: paper or plateau")
    with one_blas_thread():
        return _analyze(runs, cfg or Config(), na=na, nb=nb, nk=nk, orders=orders,
                        nk_max=nk_max, delay_order=delay_order, w=w, rule=rule, far_pp=far_pp,
                        fig6=fig6)


def _analyze(runs, cfg, **opts) -> dict:
    rows = [_row(r) for r in runs]
    out: dict[str, Any] = {
        "runs": rows,
        "measurement_runs": [r.name for r in runs if r.is_measurement],
        "left_out": [{"name": r.name, "subject": _subject_of(r), "session": r.session,
                      "run": r.number, "kind": r.kind, "reason": r.left_out}
                     for r in runs if r.left_out],
        "onsets_s": list(cfg.target.onsets_s),
        "subject_ids": _ordered(_subject_of(r) for r in runs),
    }
    conds = _ordered(r.condition for r in runs if r.is_measurement)
    if len(conds) <= 1:
        cond = conds[0] if conds else None
        group = [r for r in runs if cond is None or r.condition == cond or not r.condition]
        out.update(_analyze_group(group, cfg, **opts))
        out["measurement_runs"] = [r.name for r in group if r.is_measurement]
        out["conditions"] = [cond] if cond is not None else []
    else:
        out["conditions"] = {c: _analyze_group([r for r in runs if r.condition == c], cfg,
                                               **opts) for c in conds}
    return out


def _analyze_group(runs, cfg, *, na, nb, nk, orders, nk_max, delay_order, w, rule, far_pp,
                   fig6) -> dict:
    """The numbers of one condition (``analyze_runs``)."""
    from pilot_models import order as od
    from pilot_models import theory as th
    from pilot_models.arx import NK_MAX, fit_arx

    nk_max = NK_MAX if nk_max is None else nk_max
    w = th.frequency_grid(0.1, 30.0, 120) if w is None else np.asarray(w)
    meas = [r for r in runs if r.is_measurement]
    sids = _ordered(_subject_of(r) for r in runs)
    out: dict[str, Any] = {"measurement_runs": [r.name for r in meas]}
    subjects = {s: _subject_performance([r for r in runs if _subject_of(r) == s])
                for s in sids}
    out["subjects"] = subjects
    gains = _ordered(r.disturbance_gain for r in (meas or runs) if r.disturbance_gain
                     is not None)
    gain = gains[0] if gains else float(cfg.disturbance.gain)
    cfg = with_recorded_sets(cfg, meas)
    sets = list(cfg.pilot.sets)
    if fig6:
        f6 = fig6_values(cfg, gain, sets)
        out["fig6"] = {"disturbance_gain_deg": gain, "max_ey_m": f6,
                       "how": "batch kernel, no remnant, measurement window (reproduce fig6)",
                       "paper_at_4_deg": dict(PAPER_FIG6_AT_4),
                       "paper_subjects_best_max_ey_m": list(PAPER_BEST_MAX_EY)}
        if len(gains) > 1:
            out["fig6"]["note"] = (f"the measurement runs were recorded at {len(gains)} "
                                   f"disturbance gains ({', '.join(map(str, gains))} deg); "
                                   f"Fig. 6 is at the first")
        for s in subjects.values():
            best = s.get("best_max_ey_m")
            if best is not None:
                s["fig6_better_than"] = [m for m in sets if f6[m] > best]
                s["fig6_worse_than"] = [m for m in sets if f6[m] < best]
    if not meas:
        return out
    n = min(r.u.shape[0] for r in meas)
    k0 = meas[0].start
    t = meas[0].t[k0:n]
    traces = np.array([r.e_y[k0:n] for r in meas])
    by_subject = {s: [i for i, r in enumerate(meas) if _subject_of(r) == s] for s in sids}
    by_subject = {s: ix for s, ix in by_subject.items() if ix}
    out["fig14"] = {
        "t": t.tolist(),
        "e_y": {r.name: tr.tolist() for r, tr in zip(meas, traces)},
        "mean": traces.mean(axis=0).tolist(),
        "subjects": {s: {"runs": [meas[i].name for i in ix],
                         "mean": traces[ix].mean(axis=0).tolist()}
                     for s, ix in by_subject.items()},
    }
    recs = [r.record() for r in meas]
    table = od.order_table(recs, orders, orders, nk, delay_order=delay_order, nk_max=nk_max)
    paper = od.paper_rule(table)
    strict = od.paper_rule(table, strict=True)
    bic = od.bic_rule(table)
    plateau = plateau_on_table(table)
    if na is None or nb is None:
        chosen_by = rule
        na, nb = (paper.na, paper.nb) if rule == "paper" else (plateau.na, plateau.nb)
    else:
        chosen_by = "given"
    fits, models = [], []
    for r, (kf, ke) in zip(meas, table.nk):
        u, f_t, e_y, k0, rows = r.fit_signals()
        m = fit_arx(u, f_t, e_y, na, nb, (kf, ke), start=k0, dt=1.0 / r.rate_hz, rows=rows)
        d = m.to_dict()
        d["name"] = r.name
        d["subject"] = _subject_of(r)
        d["vaf"] = _finite(m.vaf)
        fits.append(d)
        models.append(m)
    frf = np.array([th.arx_responses(m, w)[2] for m in models])
    mean = frf.mean(axis=0)
    theory = {mdl: th.theory_for(cfg, w, mdl) for mdl in sets}
    ref = theory.get("FB", mean)

    def bode(h):
        return {"mag_db": th.magnitude_db(h).tolist(), "phase_deg": th.phase_deg(h, ref).tolist()}

    # Does the pooled order represent every subject? Its VAF and stability there against
    # the subject's own order (the plateau rule on its rows of the table).
    rep: dict[str, dict] = {}
    for s, ix in by_subject.items():
        own = plateau_on_table(_table_rows(table, ix))
        oi, oj = table.index(own.na, own.nb)
        own_vaf = _mean(table.vaf[ix, oi, oj])
        pooled_vaf = _mean([models[i].vaf for i in ix])
        unstable = sum(not models[i].stable for i in ix)
        reasons = []
        if unstable:
            reasons.append(f"{unstable} of {len(ix)} fits unstable at ARX({na},{nb})")
        gap = own_vaf - pooled_vaf if math.isfinite(own_vaf) else math.nan
        gap = 0.0 if abs(gap) < 1e-6 else gap  # the same order: equal up to rounding
        if not math.isfinite(pooled_vaf) or (math.isfinite(gap) and gap > far_pp):
            reasons.append(f"mean VAF {_pct(pooled_vaf)} at ARX({na},{nb}) vs {_pct(own_vaf)} "
                           f"at its own ARX({own.na},{own.nb})")
        rep[s] = {"pooled": {"na": na, "nb": nb, "mean_vaf_pct": pooled_vaf,
                             "unstable_fits": unstable, "fits": len(ix)},
                  "own": {"na": own.na, "nb": own.nb, "mean_vaf_pct": own_vaf,
                          "rule": "plateau", "path": own.path},
                  "vaf_gap_pp": gap, "represented": not reasons, "reasons": reasons}
    represents_all = all(v["represented"] for v in rep.values())
    decided = "pooled order" if represents_all else "per-subject orders"
    note = (f"ARX({na},{nb}) represents every subject") if represents_all else (
        f"ARX({na},{nb}) does not represent every subject: "
        + "; ".join(f"{s}: {', '.join(v['reasons'])}" for s, v in rep.items()
                    if not v["represented"])
        + "; the nearest pilot sets are decided with each subject at its own order")
    subj_frf: dict[str, dict] = {}
    for s, ix in by_subject.items():
        h_pooled = frf[ix].mean(axis=0)
        own = rep[s]["own"]
        if (own["na"], own["nb"]) == (na, nb):
            h_own = h_pooled
        else:
            h_own = np.array([th.arx_responses(_fit_at(
                meas[i], own["na"], own["nb"], table.nk[i]), w)[2] for i in ix]).mean(axis=0)
        d_pooled = {m: model_distance(h_pooled, theory[m], w) for m in sets}
        d_own = {m: model_distance(h_own, theory[m], w) for m in sets}
        near_p, near_o = nearest_set(d_pooled), nearest_set(d_own)
        pick = near_p if represents_all else near_o
        used = d_pooled if represents_all else d_own
        subjects[s].update({
            "mean_vaf_pct": rep[s]["pooled"]["mean_vaf_pct"],
            "stable_fits": len(ix) - rep[s]["pooled"]["unstable_fits"],
            "own_order": {k: rep[s]["own"][k] for k in ("na", "nb", "mean_vaf_pct", "rule")},
            "distances": {"pooled_order": d_pooled, "own_order": d_own},
            "nearest_model_pooled_order": near_p,
            "nearest_model_own_order": near_o,
            "nearest_model": pick,
            "nearest_distance_db": used[pick]["d_db"] if pick else None,
            "decided_with": decided,
        })
        subj_frf[s] = {**bode(h_pooled), **({"own_order": bode(h_own)}
                                             if h_own is not h_pooled else {})}
    out["order"] = {
        "table": table.to_dict(), "paper": paper.to_dict(), "paper_strict": strict.to_dict(),
        "bic": bic.to_dict(), "plateau": plateau.to_dict(), "rule": chosen_by,
        "chosen": {"na": na, "nb": nb},
        "subjects": rep, "represents_all": represents_all, "far_pp": far_pp, "note": note,
    }
    out["fits"] = fits
    out["vaf_mean"] = float(np.mean([f["vaf"] if f["vaf"] is not None else -np.inf
                                     for f in fits]))
    out["frf"] = {
        "w": w.tolist(),
        "runs": {r.name: bode(h) for r, h in zip(meas, frf)},
        "mean": {**bode(mean), "how": "complex mean of the runs' Y_ft+ey"},
        "subjects": subj_frf,
        "theory": {k: bode(v) for k, v in theory.items()},
    }
    out["nearest"] = {
        "band_rad_s": list(BAND), "decided_with": decided,
        "definition": ("D = 20/ln(10) * sqrt(mean over the grid in the band of "
                       "(ln|Y/Y_th|^2 + angle(Y/Y_th)^2)), in dB: the RMS of the complex log "
                       "ratio of the subject's mean estimate Y to Eq. 19 of the set; 1 rad of "
                       "phase counts as 1 neper = 8.686 dB (6.6 deg as 1 dB); rms_db and "
                       "rms_deg are its magnitude and phase parts"),
    }
    return out


def _fit_at(r: RunSignals, na: int, nb: int, nk) -> Any:
    """ARX(na, nb) at delays nk over the run's intact samples."""
    from pilot_models.arx import fit_arx

    u, f_t, e_y, k0, rows = r.fit_signals()
    return fit_arx(u, f_t, e_y, na, nb, nk, start=k0, dt=1.0 / r.rate_hz, rows=rows)


def _pct(v: float) -> str:
    return f"{v:.1f} %" if math.isfinite(v) else "-inf %"


def _subject_performance(runs: Sequence[RunSignals]) -> dict:
    """A subject's runs and scores (measurement window): best max|e_y| over its valid
    complete runs of any kind (as the paper reads it off Fig. 13b) and over its
    measurement runs."""
    ok = [r for r in runs if r.complete and r.left_out is None]
    meas = [r for r in ok if r.kind == "measurement"]

    def scores(rs):
        return [window_measures(r.e_y[r.window], 0, finite_only=True) for r in rs]

    s_ok, s_meas = scores(ok), scores(meas)
    best = min(range(len(ok)), key=lambda i: s_ok[i]["max_ey_m"]) if ok else None
    return {
        "runs": [r.name for r in runs],
        "sessions": sorted({r.session for r in runs if r.session is not None}),
        "measurement_runs": [r.name for r in meas],
        "training_runs": [r.name for r in ok if r.kind == "training"],
        "left_out": [r.name for r in runs if r.left_out],
        "input": _ordered(_input_of(r) for r in meas),
        "mean_rms_ey_m": float(np.mean([s["rms_ey_m"] for s in s_meas])) if meas else None,
        "best_max_ey_m": s_ok[best]["max_ey_m"] if best is not None else None,
        "best_max_ey_run": ok[best].name if best is not None else None,
        "best_max_ey_measurement_m": (min(s["max_ey_m"] for s in s_meas) if meas else None),
        "nearest_model": None,
    }


# ----------------------------------------------------------------------------- figures


def groups_of(res: dict) -> list[tuple[str | None, dict]]:
    """(condition, numbers) of each analysed condition: one (its name or None, ``res``)
    when the numbers are at the top, else one per ``res['conditions']`` entry."""
    conds = res.get("conditions")
    if isinstance(conds, dict):
        return list(conds.items())
    return [(conds[0] if conds else None, res)]


def make_figures(res: dict) -> dict:
    """Figures 13-18 drawn from ``res`` alone (what they plot is what the JSON holds). With
    more than one condition, Figs. 14-18 are per condition, keyed ``<condition>/figNN``."""
    import matplotlib

    matplotlib.use("Agg")
    figs = {"fig13": _fig13(res)}
    groups = groups_of(res)
    for cond, g in groups:
        prefix = f"{cond}/" if len(groups) > 1 else ""
        for k, v in _group_figures(g, res["onsets_s"]).items():
            figs[prefix + k] = v
    figs.update(_pilot_fit_figures(res))
    return figs


def _colour(i: int) -> str:
    return f"C{i % 10}"


def subplots(*grid: int, figsize=None, layout=None, **kw):
    """``plt.subplots`` without pyplot: a ``Figure`` nobody keeps, so a study of many
    conditions (6 figures each) does not pile up pyplot's figures, nor its "more than 20
    figures" warning on the experimenter's terminal; garbage once its PNG is written."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*grid, **kw)


def _fig13(res: dict):
    """Every run of every subject, in the order flown (x: the subject's run count): training
    open circles, measurement filled, left-out or incomplete runs crosses."""
    runs = res["runs"]
    sids = res.get("subject_ids") or _ordered(r.get("subject", NO_SUBJECT) for r in runs)
    fig, ax = subplots(2, 1, figsize=(9, 6), sharex=True)
    for si, s in enumerate(sids):
        rs = [r for r in runs if r.get("subject", NO_SUBJECT) == s]
        x = np.arange(1, len(rs) + 1)
        meas = np.array([r["measurement"] for r in rs], bool)
        bad = np.array([bool(r.get("left_out")) or not r["complete"] for r in rs], bool)
        c = _colour(si) if len(sids) > 1 else "C0"
        label = s if len(sids) > 1 else "all runs"
        for a, key in ((ax[0], "rms_ey_m"), (ax[1], "max_ey_m")):
            y = np.array([r[key] for r in rs], float)
            a.plot(x, y, "o-", color=c, mfc="white", ms=3.5, lw=0.8, label=label, gid=s)
            a.plot(x[meas], y[meas], "o", color=c, ms=4.5, gid=f"{s} measurement")
            if bad.any():
                a.plot(x[bad], y[bad], "x", color="C3", ms=7, mew=1.5, gid=f"{s} left out")
    for a in ax:  # what the markers mean, once
        a.plot([], [], "o", color="0.3", mfc="white", ms=3.5, label="training run")
        a.plot([], [], "o", color="0.3", ms=4.5, label="measurement run")
        if any(r.get("left_out") or not r["complete"] for r in runs):
            a.plot([], [], "x", color="C3", ms=7, mew=1.5, label="left out / incomplete")
    groups = groups_of(res)
    f6 = groups[0][1].get("fig6") if len(groups) == 1 else None
    if f6:
        for k, (m, v) in enumerate(f6["max_ey_m"].items()):
            ax[1].axhline(v, color="0.3", ls=(0, (1 + k, 2)), lw=0.9,
                          label=f"{m} model, Fig. 6 ({v:.2f} m)", gid=f"fig6 {m}")
    ax[0].set_ylabel("RMS(e_y) [m]")
    ax[1].set_ylabel("max|e_y| [m]")
    for a in ax:
        a.grid(alpha=0.3)
        a.set_ylim(bottom=0)
    ax[1].set_xlabel("run (per subject, in the order flown)")
    from matplotlib.ticker import MaxNLocator

    ax[1].xaxis.set_major_locator(MaxNLocator(integer=True))
    ax[0].set_title(f"Fig. 13: performance of every run of {len(sids)} subject(s) "
                    "(measurement window)")
    ax[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    handles = [h for h in ax[1].get_legend_handles_labels()[0]
               if str(h.get_gid() or "").startswith("fig6 ")]
    if handles:
        ax[1].legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                     frameon=False)
    fig.tight_layout()
    return fig


def _group_figures(g: dict, onsets: Sequence[float]) -> dict:
    figs: dict[str, Any] = {}
    if "fig14" not in g:
        return figs
    f14 = g["fig14"]
    subj = f14.get("subjects") or {NO_SUBJECT: {"runs": list(f14["e_y"]), "mean": f14["mean"]}}
    sids = list(subj)
    colour = {s: _colour(i) for i, s in enumerate(sids)}
    t = np.array(f14["t"])
    fig, axes = subplots(len(sids), 1, figsize=(9, 1.2 + 2.0 * len(sids)), sharex=True,
                             squeeze=False)
    for a, s in zip(axes[:, 0], sids):
        for name in subj[s]["runs"]:
            a.plot(t, f14["e_y"][name], color=colour[s], lw=0.6, alpha=0.5, gid=name)
        a.plot(t, subj[s]["mean"], color="k", lw=1.8, label="mean", gid="mean")
        for o in onsets:
            a.axvline(o, color="g", ls="--", lw=0.8)
        a.set_ylabel(f"{s}: e_y [m]")
        a.grid(alpha=0.3)
    axes[0, 0].set_title("Fig. 14: e_y of each subject's measurement runs and their mean "
                         "(onsets dashed)")
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    figs["fig14"] = fig

    o = g["order"]
    path = o["paper"]["path"]
    tab = o["table"]
    fig, a = subplots(figsize=(9, 3.8))
    na_v, nb_v = tab["na_values"], tab["nb_values"]
    px = [s["n_params"] for s in path]
    cells = [(na_v.index(s["na"]), nb_v.index(s["nb"])) for s in path]
    vaf = np.array(tab["vaf"])
    run_subject = [f["subject"] for f in g["fits"]]
    for r in range(vaf.shape[0]):
        a.plot(px, np.clip([vaf[r, i, j] for i, j in cells], -50, 100),
               color=colour.get(run_subject[r], "C0"), lw=0.5, alpha=0.4)
    if len(sids) > 1:
        for s in sids:
            rows = [k for k, x in enumerate(run_subject) if x == s]
            ys = [float(np.mean(vaf[rows, i, j])) for i, j in cells]
            a.plot(px, np.clip(ys, -50, 100), "--", color=colour[s], lw=1.2,
                   label=f"mean {s}", gid=f"mean {s}")
    a.plot(px, np.clip([s["mean_vaf"] for s in path], -50, 100), "ko-", lw=2, ms=4,
           label="mean over all runs", gid="mean")
    ch = o["chosen"]
    a.axvline(ch["na"] + 2 * ch["nb"], color="C3", ls=":", lw=2,
              label=f"chosen ARX({ch['na']},{ch['nb']}) ({o.get('rule', 'paper')})",
              gid="chosen")
    if "plateau" in o:
        pl = o["plateau"]
        a.axvline(pl["na"] + 2 * pl["nb"], color="C2", ls="-.", lw=1.2,
                  label=f"plateau rule ARX({pl['na']},{pl['nb']})", gid="plateau")
        pa = o["paper"]
        a.axvline(pa["na"] + 2 * pa["nb"], color="C1", ls="--", lw=1.2,
                  label=f"paper's rule ARX({pa['na']},{pa['nb']})", gid="paper")
    a.set_xticks(px, [f"{s['n_params']}\n({s['na']},{s['nb']})" for s in path], fontsize=7)
    a.set_title(f"Fig. 15: VAF along the order path, all {vaf.shape[0]} measurement runs "
                "pooled (below -50 % clipped)")
    a.set_xlabel("free parameters n_a + 2 n_b (n_a, n_b)")
    a.set_ylabel("VAF [%]")
    a.set_ylim(-50, 100)
    a.grid(alpha=0.3)
    a.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    figs["fig15"] = fig

    fits = g["fits"]
    fig, a = subplots(figsize=(9, 3.6))
    v = [f["vaf"] if f["vaf"] is not None else np.nan for f in fits]
    x, gap, prev = [], 0, None
    for k, f in enumerate(fits):  # a gap between subjects
        gap += prev is not None and f["subject"] != prev
        prev = f["subject"]
        x.append(k + 1 + gap)
    a.bar(x, v, color=[colour.get(f["subject"], "C0") for f in fits])
    ticks, labels = [], []
    for s in sids:
        xs = [xi for xi, f in zip(x, fits) if f["subject"] == s]
        m = g["subjects"].get(s, {}).get("mean_vaf_pct")
        if not xs:
            continue
        ticks.append((min(xs) + max(xs)) / 2)
        labels.append(f"{s}\nmean {m:.1f} %" if m is not None and math.isfinite(m) else s)
        if m is not None and math.isfinite(m):
            a.hlines(m, min(xs) - 0.4, max(xs) + 0.4, color="k", lw=1.5,
                     label="subject's mean" if s == sids[0] else None)
    a.axhline(g["vaf_mean"], color="k", ls="--", lw=1,
              label=f"mean over all runs {g['vaf_mean']:.1f} %")
    a.set_xticks(ticks, labels, fontsize=8)
    a.set_xlabel("measurement runs, grouped by subject")
    a.set_ylabel("VAF [%]")
    a.set_ylim(bottom=min(0.0, np.nanmin(v) if np.isfinite(v).any() else 0.0), top=100)
    a.set_title(f"Fig. 16: VAF per measurement run at ARX({ch['na']},{ch['nb']}) "
                "(simulated ARX output, Eq. 22)")
    a.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    a.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    figs["fig16"] = fig

    fr = g["frf"]
    w = np.array(fr["w"])
    subj_frf = fr.get("subjects") or {NO_SUBJECT: fr["mean"]}
    cols = min(len(sids), 2)
    rows = -(-len(sids) // cols)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9 if cols > 1 else 8, 5.0 * rows), layout="constrained")
    outer = fig.add_gridspec(rows, cols, hspace=0.08)
    for k, s in enumerate(sids):
        inner = outer[k // cols, k % cols].subgridspec(2, 1, hspace=0.0)
        am = fig.add_subplot(inner[0])  # magnitude, then phase: axes 2k and 2k + 1
        ap = fig.add_subplot(inner[1], sharex=am)
        am.tick_params(labelbottom=False)
        for name in subj[s]["runs"]:
            d = fr["runs"][name]
            am.semilogx(w, d["mag_db"], color=colour[s], lw=0.6, alpha=0.5, gid=name)
            ap.semilogx(w, d["phase_deg"], color=colour[s], lw=0.6, alpha=0.5, gid=name)
        am.semilogx(w, subj_frf[s]["mag_db"], "k", lw=1.8, label=f"{s} mean", gid="mean")
        ap.semilogx(w, subj_frf[s]["phase_deg"], "k", lw=1.8, gid="mean")
        for a in (am, ap):
            a.axvspan(*BAND, color="0.93", zorder=0)
        am.set_title(f"{s}: {len(subj[s]['runs'])} runs at ARX({ch['na']},{ch['nb']})",
                     fontsize=9)
        _bode_labels((am, ap))
        am.legend(fontsize=7, loc="lower right")
    fig.suptitle("Fig. 17: Y_ft+ey of each measurement run and each subject's mean "
                 f"(grey: {BAND[0]}-{BAND[1]} rad/s)", fontsize=10)
    figs["fig17"] = fig

    fig, ax = subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for s in sids:
        gid = "mean" if len(sids) == 1 else f"mean:{s}"
        near = g["subjects"].get(s, {}).get("nearest_model")
        label = f"{s} (mean of {len(subj[s]['runs'])})" + (f", nearest {near}" if near else "")
        ax[0].semilogx(w, subj_frf[s]["mag_db"], color=colour[s], lw=2, label=label, gid=gid)
        ax[1].semilogx(w, subj_frf[s]["phase_deg"], color=colour[s], lw=2, gid=gid)
    styles = ("--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1)))
    tones = ("k", "C4", "C5", "C7", "C8", "C9")  # the subjects have C0, C1, ...
    for i, (k, d) in enumerate(fr["theory"].items()):
        ls, c = styles[i % len(styles)], tones[i % len(tones)]
        ax[0].semilogx(w, d["mag_db"], color=c, ls=ls, lw=1.3, label=f"Eq. 19 {k}", gid=k)
        ax[1].semilogx(w, d["phase_deg"], color=c, ls=ls, lw=1.3, gid=k)
    for a in ax:
        a.axvspan(*BAND, color="0.93", zorder=0)
    ax[0].set_title(f"Fig. 18: each subject's mean Y_ft+ey against Eq. 19 of every pilot set "
                    f"(grey: {BAND[0]}-{BAND[1]} rad/s, where nearness is measured)",
                    fontsize=10)
    _bode_labels(ax)
    ax[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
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
    fig.savefig(buf, format="png", dpi=PNG_DPI, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _clean(obj: Any) -> Any:
    from sessions.files import json_safe

    return json_safe(obj)


# ----------------------------------------------------------------------------- files


def _slug(name: str | None) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name or "") or "condition"


def _num(v: Any, fmt: str = ".3f") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, fmt)


#: The files every report has (others come per condition), checked before the analysis.
REPORT_FILES = ("analysis.json", "report.html", "runs.csv", "subjects.csv", "pilot_fit.csv")
REPORT_WRITER = "analysis report"


def check_report_folder(out: str | Path, *, force: bool = False) -> None:
    """Before the analysis (it takes seconds): ``out`` can take a report, and none of
    ``REPORT_FILES`` there is a file lrsim did not write (``sessions.outputs``)."""
    from sessions.outputs import Outputs, check_folder

    d = check_folder(out)
    rule = Outputs(REPORT_WRITER, force=force)
    for name in REPORT_FILES:
        rule.check(d / name)


def write_report(res: dict, out: str | Path, title: str = "lrsim analysis", *,
                 force: bool = False) -> dict[str, Path]:
    """report.html (figures inline), analysis.json and CSV files in folder ``out``:
    runs.csv (one row per run of the study: subject, session, run, kind, condition, verdict,
    scores, ARX fit), subjects.csv (one row per subject and condition), and per condition
    the numbers of Figs. 14, 15, 17-18. Under the rule of ``sessions.outputs``: written
    into a staging folder, then each file renamed into ``out`` (an earlier report is
    replaced, a file lrsim did not write only with ``force``; all are checked first)."""
    from sessions.outputs import Outputs

    with Outputs(REPORT_WRITER, force=force).folder(out) as stage:
        paths = _write_report_files(res, stage.dir, title)
    return {k: stage.final(p) for k, p in paths.items()}


def _write_report_files(res: dict, d: Path, title: str) -> dict[str, Path]:
    figs = make_figures(res)
    paths = {"json": d / "analysis.json", "html": d / "report.html"}
    paths["json"].write_text(json.dumps(_clean(res)), encoding="utf-8")
    groups = groups_of(res)
    many = len(groups) > 1
    fits: dict[tuple[str | None, str], dict] = {}
    for cond, g in groups:
        for f in g.get("fits", []):
            fits[(cond if many else None, f["name"])] = f
    paths["runs_csv"] = d / "runs.csv"
    with paths["runs_csv"].open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["subject", "session", "run", "name", "kind", "condition", "input",
                     "verdict", "complete", "measurement", "left_out", "rms_ey_m", "max_ey_m",
                     "na", "nb", "nk_ft", "nk_ey", "vaf_pct", "stable"])
        for i, r in enumerate(res["runs"], 1):
            f = fits.get((r.get("condition") if many else None, r["name"]), {}) \
                if r["measurement"] else {}
            wr.writerow([r.get("subject"), r.get("session"), r["number"] or i, r["name"],
                         r["kind"], r.get("condition"), r.get("input"), r.get("verdict"),
                         r["complete"], r["measurement"], r.get("left_out"), r["rms_ey_m"],
                         r["max_ey_m"], f.get("na"), f.get("nb"), f.get("nk_ft"),
                         f.get("nk_ey"), f.get("vaf"), f.get("stable")])
    paths["subjects_csv"] = d / "subjects.csv"
    sets = _ordered(m for _, g in groups for m in (g.get("fig6") or {}).get("max_ey_m", {}))
    with paths["subjects_csv"].open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["condition", "subject", "runs", "measurement_runs", "left_out",
                     "mean_rms_ey_m", "best_max_ey_m", "best_max_ey_measurement_m",
                     "disturbance_gain_deg", *[f"fig6_max_ey_m_{m}" for m in sets],
                     "na", "nb", "mean_vaf_pct", "own_na", "own_nb", "own_mean_vaf_pct",
                     "nearest_model", "decided_with", "nearest_distance_db",
                     *[f"d_db_{m}" for m in sets]])
        for cond, g in groups:
            f6 = (g.get("fig6") or {}).get("max_ey_m", {})
            ch = (g.get("order") or {}).get("chosen", {})
            for s, v in g.get("subjects", {}).items():
                own = v.get("own_order") or {}
                used = "own_order" if v.get("decided_with") == "per-subject orders" \
                    else "pooled_order"
                dist = (v.get("distances") or {}).get(used, {})
                wr.writerow([cond, s, len(v["runs"]), len(v["measurement_runs"]),
                             len(v["left_out"]), v.get("mean_rms_ey_m"), v.get("best_max_ey_m"),
                             v.get("best_max_ey_measurement_m"),
                             (g.get("fig6") or {}).get("disturbance_gain_deg"),
                             *[f6.get(m) for m in sets], ch.get("na"), ch.get("nb"),
                             v.get("mean_vaf_pct"), own.get("na"), own.get("nb"),
                             own.get("mean_vaf_pct"), v.get("nearest_model"),
                             v.get("decided_with"), v.get("nearest_distance_db"),
                             *[(dist.get(m) or {}).get("d_db") for m in sets]])
    for cond, g in groups:
        sfx = f"_{_slug(cond)}" if many else ""
        key = f"{cond}/" if many else ""
        if "fig14" in g:
            paths[f"{key}ey_csv"] = p = d / f"fig14_e_y{sfx}.csv"
            f14 = g["fig14"]
            names = list(f14["e_y"])
            subj = f14.get("subjects") or {}
            extra = list(subj) if len(subj) > 1 else []
            with p.open("w", newline="") as fh:
                wr = csv.writer(fh)
                wr.writerow(["t_s", *names, "mean", *[f"mean {s}" for s in extra]])
                cols = [f14["t"], *[f14["e_y"][n] for n in names], f14["mean"],
                        *[subj[s]["mean"] for s in extra]]
                wr.writerows(zip(*cols))
        if "order" in g:
            paths[f"{key}order_csv"] = p = d / f"fig15_orders{sfx}.csv"
            o = g["order"]
            tab = o["table"]
            subs = list(o.get("subjects", {})) if len(o.get("subjects", {})) > 1 else []
            vaf = np.array(tab["vaf"])
            rs = [f["subject"] for f in g["fits"]]
            with p.open("w", newline="") as fh:
                wr = csv.writer(fh)
                wr.writerow(["na", "nb", "n_params", "mean_vaf_pct", "all_stable", "on_path",
                             "taken", "plateau_rule", *[f"mean_vaf_pct {s}" for s in subs]])
                path = {(s["na"], s["nb"]): s for s in o["paper"]["path"]}
                pl = o.get("plateau", {})
                for i, na in enumerate(tab["na_values"]):
                    for j, nb in enumerate(tab["nb_values"]):
                        s = path.get((na, nb))
                        st = all(tab["stable"][r][i][j] for r in range(len(tab["stable"])))
                        per = [float(np.mean(vaf[[k for k, x in enumerate(rs) if x == sid],
                                                 i, j])) for sid in subs]
                        wr.writerow([na, nb, tab["n_params"][i][j], tab["mean_vaf"][i][j], st,
                                     s is not None, bool(s and s["taken"]),
                                     (pl.get("na"), pl.get("nb")) == (na, nb), *per])
        if "frf" in g:
            paths[f"{key}frf_csv"] = p = d / f"fig17_18_frf{sfx}.csv"
            fr = g["frf"]
            series = [(f"{n} {q}", v[q]) for n, v in fr["runs"].items()
                      for q in ("mag_db", "phase_deg")]
            series += [(f"mean {q}", fr["mean"][q]) for q in ("mag_db", "phase_deg")]
            series += [(f"mean {s} {q}", v[q]) for s, v in fr.get("subjects", {}).items()
                       for q in ("mag_db", "phase_deg")]
            series += [(f"theory {k} {q}", v[q]) for k, v in fr["theory"].items()
                       for q in ("mag_db", "phase_deg")]
            with p.open("w", newline="") as fh:
                wr = csv.writer(fh)
                wr.writerow(["w_rad_s", *[s[0] for s in series]])
                wr.writerows(zip(fr["w"], *[s[1] for s in series]))
    paths.update(_pilot_fit_csv(res, d))
    paths["html"].write_text(_page(res, figs, title, groups), encoding="utf-8")
    return paths


_STYLE = ("body{font-family:sans-serif;max-width:960px;margin:auto;padding:0 12px;"
          "line-height:1.4} img{max-width:100%} table{border-collapse:collapse;margin:8px 0;"
          "font-size:90%} th,td{border:1px solid #bbb;padding:3px 7px;text-align:right} "
          "th{background:#eee} td.l,th.l{text-align:left} .warn{color:#a00} "
          "figure{margin:16px 0} p.small{font-size:88%;color:#333} "
          # a wide table (the pilot-model fit's 13 columns) kept within the page: fixed
          # columns that wrap anywhere, not a scrolled box whose last column is cut
          "table.fit{table-layout:fixed;width:100%} "
          "table.fit th,table.fit td{overflow-wrap:anywhere;padding:3px 4px}")


class Flagged(str):
    """A table cell's text marked as doubtful: drawn in the warning colour with ``why`` as
    its tooltip (the page says it in words too)."""

    why: str

    def __new__(cls, text: str, why: str) -> Flagged:
        obj = super().__new__(cls, text)
        obj.why = why
        return obj


def _table(head: list[str], rows: list[list[Any]], cls: str | None = None) -> str:
    """An HTML table: numbers right-aligned, text left-aligned (by the first row's cells);
    ``Flagged`` cells in the warning colour; ``cls``: the table's class."""
    def numeric(v: Any) -> bool:
        return isinstance(v, (int, float)) or bool(re.fullmatch(r"-?[\d.]+( \(.*\))?|\d+/\d+|-",
                                                                str(v)))

    right = [bool(rows) and all(numeric(r[i]) for r in rows) for i in range(len(head))]

    def cell(tag: str, i: int, v: Any) -> str:
        names = ([] if right[i] else ["l"]) + (["warn"] if isinstance(v, Flagged) else [])
        cls = f' class="{" ".join(names)}"' if names else ""
        if isinstance(v, Flagged):
            cls += f' title="{html.escape(v.why)}"'
        return f"<{tag}{cls}>{html.escape(str(v))}</{tag}>"

    tag = f'<table class="{cls}">' if cls else "<table>"
    out = [tag + "<tr>" + "".join(cell("th", i, h) for i, h in enumerate(head)) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(cell("td", i, v) for i, v in enumerate(r)) + "</tr>")
    return "".join(out) + "</table>"


def _page(res: dict, figs: dict, title: str, groups) -> str:
    esc = html.escape
    subjects = res.get("subject_ids") or []
    n_meas = sum(len(g.get("measurement_runs", [])) for _, g in groups)
    parts = [f"<h1>{esc(title)}</h1>",
             f"<p>{len(subjects)} subject(s), {len(res['runs'])} runs, {n_meas} measurement "
             "runs" + (f" in {len(groups)} conditions" if len(groups) > 1 else "")
             + ". Numbers: analysis.json and the CSV files beside this page (runs.csv: one "
             "row per run; subjects.csv: one row per subject).</p>"]
    left = res.get("left_out") or []
    if left:
        parts.append(f"<p class='warn'>{len(left)} run(s) left out of the analysis "
                     "(crosses in Fig. 13):</p>")
        parts.append(_table(["subject", "session", "run", "file", "kind", "reason"],
                            [[x["subject"], x["session"] if x["session"] is not None else "-",
                              x["run"], x["name"], x["kind"], x["reason"]] for x in left]))
    parts.append(_figure("fig13", figs))
    for cond, g in groups:
        key = f"{cond}/" if len(groups) > 1 else ""
        if len(groups) > 1:
            parts.append(f"<h2>Condition {esc(str(cond))}</h2>")
        elif cond:
            parts.append(f"<p>Condition: {esc(str(cond))}.</p>")
        parts.extend(_group_html(g))
        for name in ("fig14", "fig15", "fig16", "fig17", "fig18"):
            if key + name in figs:
                parts.append(_figure(key + name, figs))
        parts.extend(_pilot_fit_html(res, cond, key, figs))
    return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>"
            f"{esc(title)}</title><style>{_STYLE}</style></head><body>"
            + "\n".join(parts) + "</body></html>")


def _figure(name: str, figs: dict) -> str:
    return (f'<figure id="{html.escape(name)}"><img alt="{html.escape(name)}" '
            f'src="data:image/png;base64,{_png(figs[name])}"></figure>')


def _group_html(g: dict) -> list[str]:
    esc = html.escape
    parts = []
    subj = g.get("subjects", {})
    f6 = g.get("fig6")
    if f6 and subj:
        sets = list(f6["max_ey_m"])
        rows = []
        for s, v in subj.items():
            pos = []
            if v.get("fig6_better_than"):
                pos.append("better than " + ", ".join(v["fig6_better_than"]))
            if v.get("fig6_worse_than"):
                pos.append("worse than " + ", ".join(v["fig6_worse_than"]))
            rows.append([s, ", ".join(v.get("input") or []) or "-", len(v["runs"]),
                         len(v["measurement_runs"]), _num(v.get("mean_rms_ey_m")),
                         _num(v.get("best_max_ey_m")), _num(v.get("best_max_ey_measurement_m")),
                         "; ".join(pos) or "-"])
        parts.append(f"<h3>Performance against Fig. 6 (K_dphi = {f6['disturbance_gain_deg']:g} "
                     "deg)</h3>")
        parts.append("<p>Fig. 6 at this disturbance (batch kernel, no remnant, measurement "
                     "window): " + ", ".join(f"{m} {f6['max_ey_m'][m]:.2f} m" for m in sets)
                     + ". Best max|e_y| is the smallest over the subject's valid complete runs "
                     "of any kind, as the paper reads it off Fig. 13(b). The paper, at 4 deg: "
                     "subjects " + ", ".join(f"{v:.2f}" for v in PAPER_BEST_MAX_EY)
                     + " m against FB 3.0 m and RLFF 0.28 m.</p>")
        if f6.get("note"):
            parts.append(f"<p class='warn'>{esc(f6['note'])}</p>")
        parts.append(_table(["subject", "input", "runs", "measurement", "mean RMS(e_y) m",
                             "best max|e_y| m", "best of measurement m", "against Fig. 6"],
                            rows))
    if "order" not in g:
        parts.append("<p>No measurement runs: no identification.</p>")
        return parts
    o = g["order"]
    ch = o["chosen"]
    how = {"paper": "the paper's rule", "plateau": "the plateau rule",
           "given": "--na/--nb"}[o.get("rule", "paper")]
    parts.append("<h3>ARX order (Fig. 15) and fit (Fig. 16)</h3>")
    head = (f"Given (--na/--nb) for all {len(g['fits'])} measurement runs" if how == "--na/--nb"
            else f"Chosen from all {len(g['fits'])} measurement runs pooled")
    parts.append(
        f"<p>{head}: <b>n_a={ch['na']}, n_b={ch['nb']}</b> ({how}). The paper's rule (raise "
        "the free parameters while every run is stable and the mean VAF rises) gives "
        f"ARX({o['paper']['na']},{o['paper']['nb']})"
        f" (its literal reading, stopping at the first unstable order, "
        f"ARX({o['paper_strict']['na']},{o['paper_strict']['nb']})); ours, the plateau rule "
        "(the first order on the same path where every run is stable and the mean VAF is "
        f"within 0.1 pp of the best), ARX({o['plateau']['na']},{o['plateau']['nb']}); BIC "
        f"ARX({o['bic']['na']},{o['bic']['nb']}). Mean VAF at the chosen order "
        f"{g['vaf_mean']:.1f} %. Delays per run by the delay rule, held for every order.</p>")
    rows = []
    for s, v in o["subjects"].items():
        p, own = v["pooled"], v["own"]
        rows.append([s, f"{p['fits'] - p['unstable_fits']}/{p['fits']}",
                     _num(p["mean_vaf_pct"], ".1f"), f"ARX({own['na']},{own['nb']})",
                     _num(own["mean_vaf_pct"], ".1f"), _num(v["vaf_gap_pp"], ".1f"),
                     "yes" if v["represented"] else "NO: " + "; ".join(v["reasons"])])
    parts.append(_table(["subject", f"stable at ARX({ch['na']},{ch['nb']})", "mean VAF %",
                         "own order (plateau rule)", "mean VAF % there", "gap pp",
                         "represented"], rows))
    cls = "" if o["represents_all"] else " class='warn'"
    parts.append(f"<p{cls}>{esc(o['note'])}. A subject is represented by the pooled order when "
                 "none of its fits is unstable there and its mean VAF there is within "
                 f"{o['far_pp']:g} percentage points of its mean VAF at its own order.</p>")
    nr = g.get("nearest", {})
    sets = list(g["frf"]["theory"])
    parts.append("<h3>Nearest pilot set (Fig. 18)</h3>")
    parts.append(f"<p class='small'>Distance over {BAND[0]}-{BAND[1]} rad/s: "
                 f"{esc(nr.get('definition', ''))}. Decided with the {esc(nr['decided_with'])}"
                 ". Each cell: D dB (magnitude part dB / phase part deg).</p>")
    rows = []
    for s, v in subj.items():
        if not v.get("distances"):
            continue
        used = "own_order" if v["decided_with"] == "per-subject orders" else "pooled_order"
        d = v["distances"][used]
        rows.append([s, *[f"{d[m]['d_db']:.2f} ({d[m]['rms_db']:.2f} / {d[m]['rms_deg']:.1f})"
                          for m in sets], v["nearest_model"] or "-",
                     v["nearest_model_pooled_order"] or "-", v["nearest_model_own_order"] or "-"])
    parts.append(_table(["subject", *sets, "nearest", f"at ARX({ch['na']},{ch['nb']})",
                         "at own order"], rows))
    return parts


# ----------------------------------------------------------------------------- pilot-model fit
# The fitted pilot model per subject (``sessions.fitting.analysis_fits``, kept in
# ``res["pilot_fit"]`` by ``lrsim analyze``): a table, a figure of K_t_y and K_t_phi and
# pilot_fit.csv. Absent (``--no-fit``): nothing is drawn or written.

#: The table's columns: the nine parameters in the order the paper discusses them.
FIT_COLUMNS = ("K_t_y", "K_t_phi", "K_e_phi", "tau_e_phi_s", "K_e_y", "T_e_y_s", "tau_e_y_s",
               "omega_nms", "zeta_nms")


def pilot_fit_subjects(res: dict, cond: str | None) -> dict | None:
    """{subject: {"runs", "pooled", "skipped"}} of the fits of condition ``cond``, or None
    when the analysis has no fits."""
    pf = res.get("pilot_fit")
    if not isinstance(pf, dict):
        return None
    for c in pf.get("conditions", []):
        if c.get("condition") == cond:
            return c.get("subjects") or {}
    return None


def _pilot_fit_figures(res: dict) -> dict:
    from sessions.fitting import feedforward_figure

    groups = groups_of(res)
    out = {}
    for cond, _g in groups:
        subs = pilot_fit_subjects(res, cond)
        if subs:
            out[(f"{cond}/" if len(groups) > 1 else "") + "pilot_fit"] = feedforward_figure(subs)
    return out


def _pm(v: Any, se: Any) -> str:
    if v is None:
        return "-"
    return f"{v:.3f} ± {se:.3f}" if isinstance(se, float) and math.isfinite(se) \
        else f"{v:.3f}"


def _pilot_fit_rows(subs: dict) -> list[dict]:
    """One row per subject and fit (the pool, then each run): what the table and
    pilot_fit.csv show."""
    from sessions.fitting import parameter_flags

    rows = []
    for sid, f in subs.items():
        fits = ([("pooled", f["pooled"])] if f.get("pooled") else []) + \
            [(r.get("file") or "-", r) for r in f.get("runs", [])]
        for which, r in fits:
            ok = bool(r.get("converged"))
            rows.append({"subject": sid, "fit": which,
                         "n_runs": r.get("n_runs", 1) if which == "pooled" else 1,
                         "method": r.get("method"), "converged": ok,
                         "message": r.get("message"), "vaf_pct": r.get("vaf") if ok else None,
                         "params": (r.get("params") or {}) if ok else {},
                         "stderr": (r.get("stderr") or {}) if ok else {},
                         "warnings": list(r.get("warnings") or []),
                         "flags": parameter_flags(r) if ok else {}})
        for sk in f.get("skipped", []):
            rows.append({"subject": sid, "fit": sk["file"], "n_runs": 1, "method": None,
                         "converged": False, "message": f"skipped: {sk['reason']}",
                         "vaf_pct": None, "params": {}, "stderr": {}, "warnings": [],
                         "flags": {}})
    return rows


def _pilot_fit_csv(res: dict, d: Path) -> dict[str, Path]:
    pf = res.get("pilot_fit")
    if not isinstance(pf, dict):
        return {}
    p = d / "pilot_fit.csv"
    with p.open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["condition", "subject", "fit", "n_runs", "method", "converged", "message",
                     "vaf_pct", *[c for k in FIT_COLUMNS for c in (k, f"{k}_stderr")],
                     "warnings"])
        for c in pf.get("conditions", []):
            for row in _pilot_fit_rows(c.get("subjects") or {}):
                wr.writerow([c.get("condition"), row["subject"], row["fit"], row["n_runs"],
                             row["method"], row["converged"], row["message"], row["vaf_pct"],
                             *[x for k in FIT_COLUMNS
                               for x in (row["params"].get(k), row["stderr"].get(k))],
                             " | ".join(row["warnings"])])
    return {"pilot_fit_csv": p}


def _pilot_fit_html(res: dict, cond: str | None, key: str, figs: dict) -> list[str]:
    subs = pilot_fit_subjects(res, cond)
    if subs is None:
        return []
    pf = res["pilot_fit"]
    parts = ["<h3>The paper's pilot model fitted per subject (lrsim fit)</h3>",
             f"<p>Method {html.escape(str(pf.get('method')))}: each subject's measurement runs "
             "pooled into one parameter set (SPEC §6; delays whole ticks). Values ± standard "
             "error (HAC sandwich plus the spread the delay choice adds); VAF (Eq. 22) of the "
             f"fitted model simulated from the measured inputs. {pf.get('fits', 0)} fits in "
             f"{pf.get('seconds', 0.0):.1f} s on {pf.get('workers')} worker process(es); "
             "every run's own fit: pilot_fit.csv.</p>"]
    rows = []
    for r in _pilot_fit_rows(subs):
        if r["fit"] != "pooled":
            continue
        n_fit = len(subs[r["subject"]].get("runs", []))
        if not r["converged"]:
            rows.append([r["subject"], str(n_fit), r["method"] or "-",
                         f"did not converge: {r['message']}", *["-"] * len(FIT_COLUMNS)])
            continue
        cells = [_pm(r["params"].get(k), r["stderr"].get(k)) for k in FIT_COLUMNS]
        cells = [Flagged(c, f"{k}: {r['flags'][k]}") if k in r["flags"] else c
                 for k, c in zip(FIT_COLUMNS, cells)]
        rows.append([r["subject"], str(n_fit), r["method"], _num(r["vaf_pct"], ".1f"),
                     *cells])
    for sid, f in subs.items():
        if not f.get("runs"):
            why = "; ".join(s["reason"] for s in f.get("skipped", [])) or "no measurement runs"
            rows.append([sid, "0", "-", f"not fitted: {why}", *["-"] * len(FIT_COLUMNS)])
    parts.append("<div id='pilot_fit_table'>"
                 + _table(["subject", "runs", "method", "VAF %", *FIT_COLUMNS], rows, "fit")
                 + "</div>")
    # the pools' warnings in full; of the runs' own fits (not in the table) the stop
    # contacts the pool does not already name, the rest counted (pilot_fit.csv has them)
    warned: list[tuple[str, str, str]] = []
    more: dict[str, int] = {}
    rows_all = _pilot_fit_rows(subs)
    pooled_w = {r["subject"]: set(r["warnings"]) for r in rows_all if r["fit"] == "pooled"}
    for r in rows_all:
        for w in r["warnings"]:
            if r["fit"] == "pooled":
                warned.append((r["subject"], r["fit"], w))
            elif "touches its stop" in w:
                if w not in pooled_w.get(r["subject"], set()):
                    warned.append((r["subject"], r["fit"], w))
            else:
                more[r["subject"]] = more.get(r["subject"], 0) + 1
    if warned or more:
        parts.append(f"<p class='warn'>{len(warned)} warning(s) on these fits (the flagged "
                     "cells above in this colour); read the numbers with them:</p><ul "
                     "class='warn small'>" + "".join(
                         f"<li>{html.escape(sid)}"
                         + (": " if w.startswith(which) else f", {html.escape(which)}: ")
                         + f"{html.escape(w)}</li>" for sid, which, w in warned)
                     + "".join(f"<li>{html.escape(sid)}: {n} more on its runs' own fits "
                               "(ridges, bounds: pilot_fit.csv)</li>"
                               for sid, n in more.items()) + "</ul>")
    skipped = [s for f in subs.values() for s in f.get("skipped", [])]
    if skipped:
        parts.append(f"<p class='warn'>{len(skipped)} measurement run(s) could not be fitted: "
                     + "; ".join(html.escape(f"{s['file']}: {s['reason']}") for s in skipped)
                     + "</p>")
    if key + "pilot_fit" in figs:
        parts.append(_figure(key + "pilot_fit", figs))
    return parts
