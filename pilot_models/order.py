"""ARX order selection over a set of runs (Fig. 15): the paper's rule and a BIC alternative.

The expensive part, a table of every (n_a, n_b) for every run, is computed once
(``order_table``); the rules then only read it.

* Paper rule (``paper_rule``): free parameters are added one step at a time along
  (n_a, n_b) = (1,1), (2,1), (2,2), (3,2), (3,3), (4,3), (4,4), ... (n_a and n_b raised in
  turn; n_b is shared by both inputs); starting at the first order where every run's model is
  stable, the walk stops before the first step that lowers the mean VAF over all runs. "As
  soon as adding one parameter causes one of the 40 ARX models to become unstable or the
  average VAF decreases, no more free parameters are added": an order with an unstable run is
  never chosen, but by default the walk steps over it rather than ending there (``strict``
  ends it), since at low orders single unstable fits come and go. The whole path, with the
  steps after the stop, is kept for Fig. 15.
* BIC (``bic_rule``): the order with the smallest sum over runs of N ln(RSS/N) + p ln N among
  the orders where every run is stable (a one-step criterion: it will favour higher orders
  on long, smooth records than the simulation-VAF rule).
* Plateau (``fit_path`` + ``plateau_rule``), for simulated data (Figs. 8-9): along the same
  path up to (8, 8), every run fitted with its delays chosen by the delay rule *at that
  order*; the chosen order is the first on the path (fewest free parameters) where every
  run's model is stable and the mean VAF is within PLATEAU_PP percentage points of the
  highest mean VAF of any such order on the path: where the VAF has stopped rising. The
  paper's walk cannot be used on noise-free model data: there the VAF at low orders jumps
  about (FB: 20.8 % at (2, 2), -395 % at (3, 2), 99.9998 % at (3, 3)), so stopping at the
  first drop ends at (2, 2). The rule uses no theory: how close the chosen model comes to
  Eq. 19 is a result, not a criterion. ``plateau_search`` fits the path order by order and
  stops as soon as the choice is final: once the chosen order's mean VAF is itself within
  PLATEAU_PP of 100 % (no VAF exceeds 100 %, so no later order can displace it).

Delays: given (one pair for all runs, or one pair per run), or chosen per run by the delay
rule of ``pilot_models.arx`` once, at ``delay_order`` (default the paper's n_a = 4, n_b = 3),
and then held for every order, so that the table compares orders and nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pilot_models.arx import NK_MAX, ArxData, ArxModel, Record, choose_delays, schur_stable

#: The plateau rule's tolerance (percentage points of mean VAF): see the module docstring.
PLATEAU_PP = 0.1


@dataclass
class OrderTable:
    """VAF, stability and BIC of every order for every run (axes: run, n_a, n_b)."""

    na_values: np.ndarray
    nb_values: np.ndarray
    nk: list[tuple[int, int]]  # per run (nk_ft, nk_ey)
    vaf: np.ndarray
    stable: np.ndarray
    bic: np.ndarray
    n_samples: np.ndarray

    @property
    def n_params(self) -> np.ndarray:
        """Free parameters n_a + 2 n_b of each (n_a, n_b) cell."""
        return self.na_values[:, None] + 2 * self.nb_values[None, :]

    @property
    def mean_vaf(self) -> np.ndarray:
        return np.mean(self.vaf, axis=0)

    @property
    def all_stable(self) -> np.ndarray:
        return np.all(self.stable, axis=0)

    def index(self, na: int, nb: int) -> tuple[int, int]:
        return int(np.flatnonzero(self.na_values == na)[0]), int(
            np.flatnonzero(self.nb_values == nb)[0]
        )

    def to_dict(self) -> dict:
        return {
            "na_values": self.na_values.tolist(),
            "nb_values": self.nb_values.tolist(),
            "nk": [list(p) for p in self.nk],
            "vaf": self.vaf.tolist(),
            "stable": self.stable.tolist(),
            "bic": self.bic.tolist(),
            "n_params": self.n_params.tolist(),
            "mean_vaf": self.mean_vaf.tolist(),
        }


@dataclass
class Selection:
    """An order chosen by a rule, and for the paper rule the path it walked."""

    rule: str
    na: int
    nb: int
    path: list[dict] = field(default_factory=list)  # steps: na, nb, n_params, mean_vaf, stable

    def to_dict(self) -> dict:
        return {"rule": self.rule, "na": self.na, "nb": self.nb, "path": self.path}


def prepare(
    records: Sequence[Record], na_max: int, nb_max: int, nk_max: int = NK_MAX
) -> list[ArxData]:
    """For the delay search: the R factor of each run's largest regressor, every delay up
    to nk_max with n_b up to nb_max."""
    lags = (0, nk_max + nb_max - 1)
    return [
        ArxData(
            r.u, r.f_t, r.e_y, start=r.start, na_max=na_max, lags_ft=lags, lags_ey=lags,
            dt=r.dt, rows=r.rows,
        )
        for r in records
    ]


def _is_pair(nk) -> bool:
    return len(nk) == 2 and all(isinstance(x, (int, np.integer)) for x in nk)


def run_delays(
    records: Sequence[Record],
    nk: tuple[int, int] | Sequence[tuple[int, int]] | None,
    delay_order: tuple[int, int] = (4, 3),
    nk_max: int = NK_MAX,
) -> list[tuple[int, int]]:
    """Per-run delays: as given (one pair for all, or one per run), or by the delay rule of
    ``pilot_models.arx`` at ``delay_order``."""
    if nk is None:
        na, nb = delay_order
        out = []
        for d in prepare(records, na, nb, nk_max):
            m = choose_delays(d, na, nb, range(nk_max + 1), range(nk_max + 1)).model
            out.append((m.nk_ft, m.nk_ey))
        return out
    if _is_pair(nk):
        return [(int(nk[0]), int(nk[1]))] * len(records)
    if len(nk) != len(records):
        raise ValueError(f"{len(nk)} delay pairs for {len(records)} runs")
    return [(int(a), int(b)) for a, b in nk]


def order_table(
    records: Sequence[Record],
    na_values: Sequence[int] = range(1, 9),
    nb_values: Sequence[int] = range(1, 9),
    nk: tuple[int, int] | Sequence[tuple[int, int]] | None = None,
    *,
    delay_order: tuple[int, int] = (4, 3),
    nk_max: int = NK_MAX,
) -> OrderTable:
    """Fit every (n_a, n_b) on every run: simulated VAF (Eq. 22), stability, BIC.

    Per run, one QR of the regressor of the largest order at that run's delays; then per n_b
    one small QR of its R factor, and per n_a a triangular solve (``ArxData.fit_orders``)."""
    na_v = np.asarray(list(na_values), dtype=int)
    nb_v = np.asarray(list(nb_values), dtype=int)
    delays = run_delays(records, nk, delay_order, nk_max)
    na_max, nb_max = int(na_v.max()), int(nb_v.max())
    shape = (len(records), na_v.size, nb_v.size)
    vaf = np.full(shape, -np.inf)
    stable = np.zeros(shape, dtype=bool)
    bic = np.full(shape, np.inf)
    n_samples = np.zeros(len(records), dtype=int)
    for r, (rec, (kf, ke)) in enumerate(zip(records, delays)):
        d = ArxData(
            rec.u, rec.f_t, rec.e_y, start=rec.start, na_max=na_max,
            lags_ft=(kf, kf + nb_max - 1), lags_ey=(ke, ke + nb_max - 1), dt=rec.dt,
            rows=rec.rows,
        )
        n_samples[r] = n = d.n
        for j, nb in enumerate(nb_v):
            fits = d.fit_orders([int(x) for x in na_v], int(nb), (kf, ke))
            for i, (a, b_ft, b_ey, rss) in enumerate(fits):
                stable[r, i, j] = schur_stable(a)
                v = d.vaf_of(a, b_ft, b_ey, kf, ke)
                vaf[r, i, j] = v if np.isfinite(v) else -np.inf
                p = int(na_v[i]) + 2 * int(nb)
                bic[r, i, j] = n * np.log(max(rss, 1e-300) / n) + p * np.log(n)
    return OrderTable(
        na_values=na_v, nb_values=nb_v, nk=delays, vaf=vaf, stable=stable, bic=bic,
        n_samples=n_samples,
    )


def order_path(table: OrderTable) -> list[tuple[int, int]]:
    """The sequence of orders with one more free parameter at a time, as the paper added
    them: n_a and n_b raised in turn, n_a first: (1,1), (2,1), (2,2), (3,2), (3,3), (4,3), ...
    (indices into the table)."""
    i, j = 0, 0
    path = [(0, 0)]
    while True:
        if i <= j and i + 1 < table.na_values.size:
            i += 1
        elif j + 1 < table.nb_values.size:
            j += 1
        elif i + 1 < table.na_values.size:
            i += 1
        else:
            return path
        path.append((i, j))


def paper_rule(table: OrderTable, *, strict: bool = False) -> Selection:
    """Walk ``order_path`` from its first order where every run is stable, and stop before
    the first step that lowers the mean VAF. An order where some run is unstable cannot be
    chosen; by default the walk steps over it (``strict=True``: it ends the walk, the literal
    wording, which on model-pilot data stops at n_a = 2, n_b = 1 with a VAF near 10 %,
    because low orders are erratic there)."""
    mean = table.mean_vaf
    ok = table.all_stable

    def step(i: int, j: int, taken: bool) -> dict:
        return {
            "na": int(table.na_values[i]),
            "nb": int(table.nb_values[j]),
            "n_params": int(table.n_params[i, j]),
            "mean_vaf": float(mean[i, j]),
            "all_stable": bool(ok[i, j]),
            "taken": taken,
        }

    seq = order_path(table)
    first = next((k for k, c in enumerate(seq) if ok[c]), None)
    if first is None:  # nothing is stable anywhere: report the start
        i, j = seq[0]
        return Selection("paper", int(table.na_values[i]), int(table.nb_values[j]),
                         [step(i, j, False) for i, j in seq])
    path = [step(*c, False) for c in seq[:first]]
    cur = seq[first]
    path.append(step(*cur, True))
    stopped = False
    for c in seq[first + 1 :]:
        if stopped or (strict and not ok[c]) or (ok[c] and not mean[c] > mean[cur]):
            stopped = True
            path.append(step(*c, False))
        elif ok[c]:
            cur = c
            path.append(step(*c, True))
        else:
            path.append(step(*c, False))
    return Selection("paper", int(table.na_values[cur[0]]), int(table.nb_values[cur[1]]), path)


def bic_rule(table: OrderTable) -> Selection:
    """Smallest total BIC over runs among the orders where every run is stable."""
    total = np.sum(table.bic, axis=0)
    total = np.where(table.all_stable, total, np.inf)
    if not np.isfinite(total).any():
        total = np.sum(table.bic, axis=0)
    i, j = np.unravel_index(int(np.argmin(total)), total.shape)
    return Selection("bic", int(table.na_values[i]), int(table.nb_values[j]))


def path_orders(na_max: int = 8, nb_max: int = 8) -> list[tuple[int, int]]:
    """The (n_a, n_b) of ``order_path`` for n_a in 1..na_max, n_b in 1..nb_max."""
    na, nb = 1, 1
    out = [(na, nb)]
    while True:
        if na <= nb and na < na_max:
            na += 1
        elif nb < nb_max:
            nb += 1
        elif na < na_max:
            na += 1
        else:
            return out
        out.append((na, nb))


@dataclass
class PathFit:
    """Every run's model at one order of the path (delays by the delay rule at this order)."""

    na: int
    nb: int
    models: list[ArxModel]

    @property
    def n_params(self) -> int:
        return self.na + 2 * self.nb

    @property
    def all_stable(self) -> bool:
        return all(m.stable for m in self.models)

    @property
    def mean_vaf(self) -> float:
        v = [m.vaf for m in self.models]
        return float(np.mean(v)) if np.all(np.isfinite(v)) else float("-inf")


def _fit_order(records: Sequence[Record], na: int, nb: int, nk_max: int) -> list[ArxModel]:
    """Every run at (na, nb), delays by the delay rule; where no delay pair is stable the
    pairs are not ranked (such an order cannot be chosen)."""
    ks = range(nk_max + 1)
    return [choose_delays(d, na, nb, ks, ks, rank_unstable=False).model
            for d in prepare(records, na, nb, nk_max)]


def fit_path(
    records: Sequence[Record],
    na_max: int = 8,
    nb_max: int = 8,
    nk_max: int = NK_MAX,
    progress=None,
    orders: Sequence[tuple[int, int]] | None = None,
) -> list[PathFit]:
    """Each order of ``path_orders`` (or of ``orders``) fitted on every run, its delays
    chosen by the delay rule of ``pilot_models.arx`` at that order (0..nk_max ticks)."""
    orders = path_orders(na_max, nb_max) if orders is None else list(orders)
    out = []
    for i, (na, nb) in enumerate(orders):
        out.append(PathFit(na, nb, _fit_order(records, na, nb, nk_max)))
        if progress is not None:
            progress(i + 1, len(orders))
    return out


def plateau_rule(fits: Sequence[PathFit], tol_pp: float = PLATEAU_PP) -> tuple[Selection, int]:
    """The first fit on the path whose runs are all stable and whose mean VAF is within
    ``tol_pp`` of the best such mean VAF (module docstring); its index into ``fits``. If no
    order has every run stable, the one with the highest mean VAF is returned."""
    ok = [k for k, f in enumerate(fits) if f.all_stable and np.isfinite(f.mean_vaf)]
    if ok:
        best = max(fits[k].mean_vaf for k in ok)
        pick = next(k for k in ok if fits[k].mean_vaf >= best - tol_pp)
    else:
        pick = int(np.argmax([f.mean_vaf for f in fits]))
    path = [
        {"na": f.na, "nb": f.nb, "n_params": f.n_params, "mean_vaf": f.mean_vaf,
         "all_stable": f.all_stable, "taken": k == pick}
        for k, f in enumerate(fits)
    ]
    return Selection("plateau", fits[pick].na, fits[pick].nb, path), pick


@dataclass
class PlateauResult:
    """What ``plateau_search`` found: the selection (its path: the orders fitted), every
    fit, and the index of the chosen one."""

    selection: Selection
    fits: list[PathFit]
    index: int

    @property
    def chosen(self) -> PathFit:
        return self.fits[self.index]


def plateau_search(
    records: Sequence[Record],
    na_max: int = 8,
    nb_max: int = 8,
    tol_pp: float = PLATEAU_PP,
    nk_max: int = NK_MAX,
    progress=None,
) -> PlateauResult:
    """``plateau_rule`` over ``fit_path``, fitting one order at a time and stopping once the
    choice cannot change (module docstring)."""
    orders = path_orders(na_max, nb_max)
    fits: list[PathFit] = []
    for i, (na, nb) in enumerate(orders):
        fits.append(PathFit(na, nb, _fit_order(records, na, nb, nk_max)))
        if progress is not None:
            progress(i + 1, len(orders))
        sel, k = plateau_rule(fits, tol_pp)
        if fits[k].all_stable and fits[k].mean_vaf >= 100.0 - tol_pp:
            break
    if progress is not None and len(fits) < len(orders):
        progress(len(orders), len(orders))
    return PlateauResult(sel, fits, k)


__all__ = [
    "OrderTable",
    "PLATEAU_PP",
    "PathFit",
    "PlateauResult",
    "Selection",
    "bic_rule",
    "fit_path",
    "order_path",
    "order_table",
    "paper_rule",
    "path_orders",
    "plateau_rule",
    "plateau_search",
    "prepare",
    "run_delays",
]
