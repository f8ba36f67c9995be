"""Order selection: the paper's walk over a table, and BIC on data of a known order."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from pilot_models.arx import Record
from pilot_models.order import OrderTable, bic_rule, order_path, order_table, paper_rule


def _table(mean: np.ndarray, stable: np.ndarray) -> OrderTable:
    n = 3
    return OrderTable(
        na_values=np.arange(1, mean.shape[0] + 1), nb_values=np.arange(1, mean.shape[1] + 1),
        nk=[(1, 1)] * n, vaf=np.repeat(mean[None], n, axis=0),
        stable=np.repeat(stable[None], n, axis=0), bic=np.zeros((n,) + mean.shape),
        n_samples=np.full(n, 100),
    )


def test_path_adds_one_parameter_at_a_time():
    t = _table(np.zeros((5, 4)), np.ones((5, 4), bool))
    got = [(int(t.na_values[i]), int(t.nb_values[j])) for i, j in order_path(t)]
    assert got[:7] == [(1, 1), (2, 1), (2, 2), (3, 2), (3, 3), (4, 3), (4, 4)]
    assert got[-1] == (5, 4)


def test_paper_rule_stops_when_the_mean_vaf_drops():
    mean = np.array([[10, 20, 30, 40], [15, 35, 45, 50], [20, 40, 60, 70], [25, 45, 75, 72]],
                    float)
    ok = np.ones_like(mean, bool)
    sel = paper_rule(_table(mean, ok))
    # path (1,1)10 (2,1)15 (2,2)35 (3,2)40 (3,3)60 (4,3)75 (4,4)72 -> stop at (4,3)
    assert (sel.na, sel.nb) == (4, 3)
    assert [s["taken"] for s in sel.path] == [True] * 6 + [False]
    ok[2, 2] = False  # (3,3) unstable: not admissible, the walk goes on to (4,3)
    assert (paper_rule(_table(mean, ok)).na, paper_rule(_table(mean, ok)).nb) == (4, 3)
    strict = paper_rule(_table(mean, ok), strict=True)
    assert (strict.na, strict.nb) == (3, 2)


def test_bic_finds_the_true_order_and_vaf_table_is_consistent():
    rng = np.random.default_rng(11)
    recs = []
    for _ in range(3):
        n = 3000
        f_t, e_y = rng.standard_normal(n), rng.standard_normal(n)
        rhs = lfilter([0.4, 0.2], [1.0], np.r_[0, f_t[:-1]]) + lfilter([0.3, -0.1], [1.0],
                                                                        np.r_[0, e_y[:-1]])
        u = lfilter([1.0], [1.0, -1.1, 0.4], rhs + 0.05 * rng.standard_normal(n))
        recs.append(Record(u, f_t, e_y, start=20))
    tab = order_table(recs, range(1, 5), range(1, 5), nk=(1, 1))
    assert (bic_rule(tab).na, bic_rule(tab).nb) == (2, 2)
    from pilot_models.arx import fit_arx

    i, j = tab.index(2, 2)
    direct = fit_arx(recs[0].u, recs[0].f_t, recs[0].e_y, 2, 2, (1, 1), start=20)
    assert tab.vaf[0, i, j] == np.float64(tab.vaf[0, i, j])
    assert abs(tab.vaf[0, i, j] - direct.vaf) < 1e-8
    assert tab.stable[:, i, j].all()


def test_nested_order_fits_equal_single_fits():
    from pilot_models.arx import ArxData, fit_arx

    rng = np.random.default_rng(4)
    n = 2000
    f_t = np.cumsum(rng.standard_normal(n)) * 0.1
    e_y = rng.standard_normal(n)
    u = lfilter([0.2, 0.1], [1.0, -0.8], f_t) + lfilter([0.5], [1.0, -0.3], e_y)
    u += 0.01 * rng.standard_normal(n)
    d = ArxData(u, f_t, e_y, start=30, na_max=6, lags_ft=(3, 8), lags_ey=(2, 7))
    for nb in (1, 4, 6):
        for na, (a, b_ft, b_ey, rss) in zip(range(1, 7), d.fit_orders(list(range(1, 7)), nb,
                                                                        (3, 2))):
            m = fit_arx(u, f_t, e_y, na, nb, (3, 2), start=30)
            assert np.allclose(np.concatenate([a[1:], b_ft, b_ey]), m.theta, atol=1e-8)
            assert rss == pytest.approx(m.rss, rel=1e-8)


def test_path_orders_is_the_table_path():
    from pilot_models.order import path_orders

    t = _table(np.zeros((8, 8)), np.ones((8, 8), bool))
    assert path_orders(8, 8) == [(int(t.na_values[i]), int(t.nb_values[j]))
                                 for i, j in order_path(t)]
    assert path_orders(8, 8)[:9] == [(1, 1), (2, 1), (2, 2), (3, 2), (3, 3), (4, 3), (4, 4),
                                     (5, 4), (5, 5)]


def _fit(na, nb, vafs, stable):
    from pilot_models.arx import ArxModel
    from pilot_models.order import PathFit

    def a(stable):  # poles 0 (stable) or a pole at 2
        return np.r_[1.0, 0.0 if stable else -2.0, np.zeros(na - 1)]

    models = [ArxModel(na=na, nb_ft=nb, nb_ey=nb, nk_ft=0, nk_ey=0, a=a(s), b_ft=np.ones(nb),
                       b_ey=np.ones(nb), cov=np.eye(1), sigma2=1.0, rss=1.0, n_samples=10,
                       vaf=v) for v, s in zip(vafs, stable)]
    assert [m.stable for m in models] == list(stable)
    return PathFit(na, nb, models)


def test_plateau_rule_takes_the_first_order_near_the_best():
    from pilot_models.order import plateau_rule

    fits = [
        _fit(1, 1, [20.0, 22.0], [True, True]),
        _fit(2, 1, [95.0, 99.0], [True, False]),  # best VAF but one run unstable: not eligible
        _fit(2, 2, [-300.0, 10.0], [True, True]),  # low orders jump about
        _fit(3, 2, [90.1, 90.2], [True, True]),
        _fit(3, 3, [90.2, 90.2], [True, True]),  # mean 90.2: the best
        _fit(4, 3, [90.1, 90.15], [True, True]),
    ]
    sel, k = plateau_rule(fits, tol_pp=0.1)
    assert (sel.na, sel.nb, k) == (3, 2, 3)  # 90.15 >= 90.2 - 0.1, the first such
    assert [s["taken"] for s in sel.path] == [False, False, False, True, False, False]
    sel, k = plateau_rule(fits, tol_pp=0.01)
    assert (sel.na, sel.nb) == (3, 3)
    none = [_fit(1, 1, [50.0], [False]), _fit(2, 1, [60.0], [False])]
    assert plateau_rule(none)[1] == 1  # nothing stable: the highest VAF, reported unstable


def test_plateau_search_stops_early_with_the_same_choice(cfg):
    """On RLFF's noise-free run: the search stops at ARX(5,5), VAF 100 %; fitting the
    whole path to (8,8) and applying the rule gives the same order."""
    from pilot_models.arx import Record
    from pilot_models.batch import simulate
    from pilot_models.order import fit_path, path_orders, plateau_rule, plateau_search
    from plant import channels as ch

    fr = simulate(cfg, "RLFF", remnant=False)
    rec = [Record(fr[:, ch.U], fr[:, ch.F_T], fr[:, ch.E_Y], start=500)]
    res = plateau_search(rec)
    sel, fit = res.selection, res.chosen
    assert (sel.na, sel.nb) == (5, 5) and fit.all_stable and fit.mean_vaf > 99.999
    assert [(s["na"], s["nb"]) for s in sel.path] == path_orders()[:9]
    assert [s["taken"] for s in sel.path] == [False] * 8 + [True]
    assert not res.fits[5].all_stable  # ARX(4,3): no stable model (SPEC §9)
    assert 99.1 < res.fits[6].mean_vaf < 99.3  # ARX(4,4): VAF 99.2 % (SPEC §9)
    rest = fit_path(rec, orders=path_orders()[9:])  # (6,5) .. (8,8)
    full, k = plateau_rule(res.fits + rest)
    assert (full.na, full.nb, k) == (5, 5, 8) and len(full.path) == 15
