"""The pilot-model fit (pilot_models.fit): its kernels against the model pilot's own loop and
their plain-Python twins, exact recovery from noise-free runs, recovery with remnant (a small
version of the report's study), the HAC standard errors against a known truth, and the
refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from pilot_models import fit as F
from pilot_models import fit_kernels as fk
from pilot_models.batch import disturbance_terms, simulate
from pilot_models.model_pilot import pack_pilot
from plant import channels as ch
from plant.errors import UsageError
from plant.helicopter import pack_plant
from plant.task import disturbance, target


def _truth_q(cfg, model):
    return pack_pilot(cfg, model, remnant=False)


@pytest.mark.parametrize("model", ["FB", "RLFF"])
def test_kernels_are_the_model_pilots_loop(cfg, model):
    """closed_loop_u at Table 1's set is the batch kernel's u (noise-free) bit for bit;
    open_loop_u fed that run's frames gives its u again; ``candidate`` of the truth is
    ``pack_pilot``'s vector."""
    fr = simulate(cfg, model, remnant=False)
    p = pack_plant(cfg)
    q = _truth_q(cfg, model)
    run = F.FitRun.from_frames(fr, cfg)
    v = F.truth_of(cfg, model)
    qc = run.candidate(v, 10, 25)
    np.testing.assert_array_equal(qc, q)
    d = disturbance_terms(p, len(fr))
    np.testing.assert_array_equal(fk.closed_loop_u(p, q, d, len(fr)), fr[:, ch.U])
    np.testing.assert_array_equal(fk.open_loop_u(fr, q, p), fr[:, ch.U])


def test_python_twins_agree_with_the_kernels(cfg):
    """The plain-Python simulations (the bench's alternative) give the kernels' numbers, the
    closed loop from the target and disturbance alone, the open loop on remnant frames."""
    n = 1500
    fr = simulate(cfg, "RLFF", remnant=True, seed=2, duration_s=n * cfg.timing.dt)
    p = pack_plant(cfg)
    v = dict(F.truth_of(cfg, "RLFF"), K_e_phi=2.1, omega_nms=10.0, K_t_phi=0.7)
    q = F.FitRun.from_frames(fr, cfg).candidate(v, 7, 31)
    d = disturbance_terms(p, n)
    tg = target(np.arange(n + 1) * cfg.timing.dt, cfg).T
    u_py = fk.closed_loop_u_py(p, q, tg, d, float(disturbance(0.0, cfg)), n)
    np.testing.assert_allclose(u_py, fk.closed_loop_u(p, q, d, n), rtol=0, atol=1e-12)
    np.testing.assert_allclose(fk.open_loop_u_py(fr, q, p), fk.open_loop_u(fr, q, p),
                               rtol=0, atol=1e-12)


def test_filters_and_the_remnant_whitener(cfg):
    """arma_filter is lfilter; the whitener of Eq. 20's filter turns the recorded remnant
    into white noise (autocorrelation < 0.05 at every lag up to 20, where the remnant's is
    0.995 at lag 1)."""
    rng = np.random.default_rng(1)
    x = rng.standard_normal(500)
    b, a = np.array([0.0, 0.3, -0.1]), np.array([1.0, -1.2, 0.5])
    np.testing.assert_allclose(fk.arma_filter(b, a, x), lfilter(b, a, x), atol=1e-12)
    fr = simulate(cfg, "FB", remnant=True, seed=0)
    n = fr[:, ch.REMNANT]
    num, den = fk.remnant_whitener(cfg.remnant.omega_n, cfg.remnant.zeta_n, cfg.timing.dt)
    w = fk.arma_filter(num, den, n)[10:]

    def acf(z, lag):
        return float(np.dot(z[lag:], z[:-lag]) / np.dot(z, z))

    assert acf(n, 1) > 0.99
    assert max(abs(acf(w, lag)) for lag in range(1, 21)) < 0.05


@pytest.mark.parametrize(("nn", "nd"), [(3, 3), (4, 3), (2, 2), (5, 4), (3, 4), (1, 1)])
@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 500])
def test_filtering_rows_together_gives_each_rows_own_floats(nn, nd, n):
    """arma_filter_rows steps the rows together, with the fit's two shapes written out:
    every row is bit for bit arma_filter of that row, for any shape and length, also where
    the input is not finite (the same inf and NaN)."""
    rng = np.random.default_rng(nn * 10 + nd)
    num = rng.standard_normal(nn)
    den = np.concatenate([[1.0], 0.3 * rng.standard_normal(nd - 1)])
    x = rng.standard_normal((7, n))
    if n > 3:
        x[2, 3] = np.inf
        x[4, 1] = np.nan
        x[5, 2] = -0.0
    got = fk.arma_filter_rows(num, den, x)
    assert got.shape == x.shape
    for i in range(x.shape[0]):
        want = fk.arma_filter(num, den, x[i])
        assert np.array_equal(got[i], want, equal_nan=True), (i, got[i][:6], want[:6])
        assert np.array_equal(np.signbit(got[i]), np.signbit(want))


def test_the_scans_normal_equations_are_the_sums_one_at_a_time():
    """scan_gram adds its 36 sums in one pass over the rows: each is bit for bit the sum
    taken alone in row order (plain Python floats, one sum at a time), weights and the
    rows' start k0 included, added into what gram and rhs held."""
    rng = np.random.default_rng(7)
    n, k0, n_ey, n_ephi = 400, 40, 9, 23
    sig = rng.standard_normal((6, n))
    y = rng.standard_normal(n)
    w = rng.random(n) * (rng.random(n) > 0.1)  # (the fit's are 0 or 1: any weight here)
    gram = rng.standard_normal((7, 7))
    rhs = rng.standard_normal(7)
    g_want, h_want = gram.copy(), rhs.copy()
    yy = fk.scan_gram(sig, y, w, k0, n_ey, n_ephi, gram, rhs)
    shift = [0, n_ephi, n_ey, n_ey + n_ephi]
    reg = [(int(fk.SCAN_SIGNAL[i]), shift[int(fk.SCAN_SHIFT[i])]) for i in range(7)]
    yy_want = 0.0
    for k in range(k0, n):
        yy_want += float(w[k]) * float(y[k]) * float(y[k])
    for i, (si, di) in enumerate(reg):
        acc = 0.0
        for k in range(k0, n):
            acc += float(w[k]) * float(sig[si, k - di]) * float(y[k])
        h_want[i] += acc
        for j in range(i, 7):
            sj, dj = reg[j]
            acc = 0.0
            for k in range(k0, n):
                acc += float(w[k]) * float(sig[si, k - di]) * float(sig[sj, k - dj])
            g_want[i, j] += acc
            if j != i:
                g_want[j, i] += acc
    assert yy == yy_want
    assert np.array_equal(rhs, h_want) and np.array_equal(gram, g_want)


@pytest.mark.parametrize("method", F.METHODS)
def test_noise_free_runs_give_table_1_exactly(cfg, method):
    """Without remnant every criterion is zero at the truth: the fit, from its own start
    and delay search, returns Table 1's values and the delays in ticks (10, 25)."""
    for model in ("LFF", "RFF"):
        run = F.FitRun.from_frames(simulate(cfg, model, remnant=False, duration_s=20.0), cfg)
        res = F.fit(run, method)
        assert res.converged, res.message
        assert res.delays_ticks == {"tau_e_y_s": 10, "tau_e_phi_s": 25}
        truth = F.truth_of(cfg, model)
        for k in F.NAMES:
            assert res.params[k] == pytest.approx(truth[k], abs=1e-4), (model, method, k)
        assert res.vaf > 99.999


def test_pooled_fit_with_remnant_tells_the_models_apart(cfg):
    """The report's study, small: 2 runs of 30 s with remnant of FB and of RLFF, pooled.
    Each recovers its K_t_y, K_t_phi within 0.3, K_e_phi within 20 %, tau_e_phi within
    50 ms, every error within 4 standard errors (HAC); the two are told apart."""
    got = {}
    for model in ("FB", "RLFF"):
        runs = F.model_runs(cfg, model, [0, 1], duration_s=30.0)
        res = F.fit(runs)
        assert res.converged and res.method == "pem" and len(res.runs) == 2
        truth = F.truth_of(cfg, model)
        for k, tol in (("K_t_y", 0.3), ("K_t_phi", 0.3), ("K_e_phi", 0.5)):
            err = res.params[k] - truth[k]
            assert abs(err) < tol, (model, k, res.params[k])
            assert abs(err) < 4.0 * res.stderr[k], (model, k, err, res.stderr[k])
        assert abs(res.params["tau_e_phi_s"] - 0.25) <= 0.05 + 1e-9
        assert 0.0 <= res.stderr["tau_e_phi_s"] < 0.05 and res.stderr["K_t_y"] > 0
        assert 60.0 < res.vaf < 100.0
        got[model] = res.params
    assert got["RLFF"]["K_t_y"] - got["FB"]["K_t_y"] > 0.6
    assert got["RLFF"]["K_t_phi"] - got["FB"]["K_t_phi"] > 0.4


def test_open_loop_output_error_is_biased_pem_is_not(cfg):
    """The closed-loop bias the fit's default avoids: on RFF runs with remnant (4 seeds of
    30 s) the open-loop output error puts K_e_phi more than 20 % high on average (the
    remnant the delayed phi carries passes for roll feedback), pem within 10 %."""
    runs = F.model_runs(cfg, "RFF", range(4), duration_s=30.0)
    mean = {m: np.mean([F.fit(r, m).params["K_e_phi"] for r in runs]) for m in ("open", "pem")}
    assert mean["open"] > 1.2 * 2.5
    assert abs(mean["pem"] / 2.5 - 1.0) < 0.1


def test_hac_covariance_against_a_known_truth():
    """Least squares with AR(1) errors (rho 0.9, a coloured residual like the remnant's):
    over 200 replications the HAC standard error is within 30 % of the estimates' true
    spread, while the plain (J'J)^-1 sigma^2 one is less than half of it."""
    rng = np.random.default_rng(7)
    n, rho = 2000, 0.9
    t = np.arange(n) / n
    jac = np.column_stack([np.ones(n), np.sin(6 * t), t])
    est, hac, plain = [], [], []
    for _ in range(200):
        e = lfilter([1.0], [1.0, -rho], rng.standard_normal(n))
        y = jac @ np.array([1.0, 2.0, -1.0]) + e
        beta, *_ = np.linalg.lstsq(jac, y, rcond=None)
        r = y - jac @ beta
        cov, lags = F.hac_covariance(jac, r, [n])
        est.append(beta)
        hac.append(np.sqrt(np.diag(cov)))
        plain.append(np.sqrt(np.diag(np.linalg.inv(jac.T @ jac)) * (r @ r) / (n - 3)))
        assert lags >= 10
    spread = np.std(est, axis=0)
    assert np.all(np.abs(np.median(hac, axis=0) / spread - 1.0) < 0.3)
    assert np.all(np.median(plain, axis=0) / spread < 0.5)
    # no lags: White's sandwich, and with a white residual it is the plain estimate
    e = rng.standard_normal(n)
    cov0, _ = F.hac_covariance(jac, e, [n], lags=0)
    white = np.linalg.inv(jac.T @ jac) @ ((jac * e[:, None] ** 2).T @ jac) \
        @ np.linalg.inv(jac.T @ jac) * n / (n - 3)
    np.testing.assert_allclose(cov0, white, rtol=1e-10)


def test_fixed_parameters_stay_and_have_no_stderr(cfg):
    run = F.FitRun.from_frames(simulate(cfg, "RLFF", remnant=True, seed=1, duration_s=20.0),
                               cfg)
    res = F.fit(run, fixed={"omega_nms": 12.0, "zeta_nms": 0.2, "tau_e_y_s": 0.1})
    assert res.params["omega_nms"] == 12.0 and res.params["zeta_nms"] == 0.2
    assert res.delays_ticks["tau_e_y_s"] == 10
    assert res.stderr["omega_nms"] is None and res.stderr["tau_e_y_s"] is None
    assert sorted(res.fixed) == ["omega_nms", "tau_e_y_s", "zeta_nms"]


def test_runs_that_cannot_be_fitted_are_refused(cfg):
    short = F.FitRun.from_frames(simulate(cfg, "FB", remnant=True, duration_s=12.0), cfg)
    with pytest.raises(F.FitError, match="too short"):
        F.fit(short)
    fr = simulate(cfg, "FB", remnant=True, duration_s=20.0)
    smax = cfg.stick.max_deflection_rad
    pinned = fr.copy()
    pinned[800:1400, ch.STICK] = smax
    pinned[800:1400, ch.U] = smax * cfg.stick.gain
    with pytest.raises(F.FitError, match="at its stop for 40 %"):
        F.fit(F.FitRun.from_frames(pinned, cfg))
    torn = fr.copy()
    torn[1000:1100] = np.nan
    with pytest.raises(F.FitError, match="not finite"):
        F.fit(F.FitRun.from_frames(torn, cfg))
    still = fr.copy()
    still[:, ch.U] = 0.0
    with pytest.raises(F.FitError, match="u is zero"):
        F.fit(F.FitRun.from_frames(still, cfg))


@pytest.mark.parametrize("fixed, msg", [
    ({"K_x": 1.0}, "not a parameter"),
    ({"K_e_phi": "abc"}, "not a number"),
    ({"K_e_phi": math.nan}, "not a finite number"),
    ({"tau_e_phi_s": 0.255}, "whole number of ticks"),
    ({"omega_nms": 500.0}, "within"),
])
def test_bad_fixed_values(fixed, msg):
    with pytest.raises(UsageError, match=msg):
        F.check_fixed(fixed, 0.01)


def test_a_fit_that_does_not_converge_says_so(cfg, monkeypatch):
    """least_squares stopping at its evaluation limit: converged False, no params or
    stderr in the JSON row (the numbers are kept apart, marked as a failed estimate)."""
    run = F.FitRun.from_frames(simulate(cfg, "LFF", remnant=True, duration_s=20.0), cfg)
    real = F._solve

    def capped(prob, x0, n_ey, n_ephi, **kw):
        pt = real(prob, x0, n_ey, n_ephi, **kw)
        pt.status, pt.message = 0, "max_nfev"
        return pt

    monkeypatch.setattr(F, "_solve", capped)
    res = F.fit(run)
    assert not res.converged and "no convergence" in res.message
    d = res.to_dict()
    assert d["params"] is None and d["stderr"] is None and d["vaf"] is None
    assert d["failed_estimate"]["params"]["K_t_y"] == res.params["K_t_y"]


def test_arx_comparison_of_a_noise_free_fit(cfg):
    """The fitted model's Y_ft+ey against the ARX estimate: noise-free LFF at ARX(3,3)
    (the order that represents it, README) agrees within 0.5 dB / 5 deg over the band."""
    run = F.FitRun.from_frames(simulate(cfg, "LFF", remnant=False, duration_s=30.0), cfg)
    res = F.fit(run)
    cmp = F.arx_comparison(res, [run], 3, 3)
    assert len(cmp["w"]) == len(cmp["model"]["mag_db"]) == len(cmp["arx"]["phase_deg"])
    assert cmp["mismatch_db"] < 0.5 and cmp["mismatch_deg"] < 5.0


def test_the_comparison_says_when_the_arx_is_the_poorer_description(cfg):
    """Noise-free RLFF (SPEC 9): ARX(4,3) cannot represent its f_t path (unstable here) and
    the comparison calls it the poorer description; ARX(4,6) represents it (VAF ~100 %,
    its curve on Eq. 19's) and is not called the poorer."""
    run = F.FitRun.from_frames(simulate(cfg, "RLFF", remnant=False, duration_s=30.0), cfg)
    res = F.fit(run)
    low = F.arx_comparison(res, [run], 4, 3)
    assert low["model_vaf"] == res.vaf and res.vaf > 99.9
    assert low["arx_unstable_runs"] == 1 and low["poorer"] == "arx"
    high = F.arx_comparison(res, [run], 4, 6)
    assert high["arx_unstable_runs"] == 0
    assert high["arx_vaf"] == pytest.approx(high["arx"]["runs"][0]["vaf"])
    assert high["arx_vaf"] > 99.9 and high["poorer"] is None
    assert high["mismatch_db"] < 0.5 and high["mismatch_deg"] < 5.0
    # ARX(4,4): VAF 99.2 %, yet 11.6 dB / 110 deg off Eq. 19 somewhere in the band; it
    # leaves out 0.8 % of u where the model leaves out nothing: the poorer description
    four = F.arx_comparison(res, [run], 4, 4)
    assert four["arx_unstable_runs"] == 0 and 99.0 < four["arx_vaf"] < 99.9
    assert four["mismatch_db"] > 5.0 and four["poorer"] == "arx"


def test_the_comparison_takes_the_delay_rules_separate_pair(cfg):
    """SPEC 9: noise-free RLFF at ARX(4,5) matches Eq. 19 within 0.03 dB / 1.7 deg - at the
    delay rule's separate pair (nk_ft 0, nk_ey 15; measured 0.032 dB / 1.64 deg); at the
    best common delay (0) it is 1.3 dB / 3.8 deg off, which the comparison used to print
    as the model's mismatch."""
    run = F.FitRun.from_frames(simulate(cfg, "RLFF", remnant=False, duration_s=30.0), cfg)
    res = F.fit(run)
    cmp = F.arx_comparison(res, [run], 4, 5)
    got = cmp["arx"]["runs"][0]
    assert (got["nk_ft"], got["nk_ey"]) == (0, 15) and got["stable"]
    assert cmp["mismatch_db"] < 0.035 and cmp["mismatch_deg"] < 1.7
    assert cmp["poorer"] is None


def test_the_delay_rule_along_the_axes_fits_only_them_and_finds_the_grids_pair(cfg):
    """choose_delays(search="axes") fits the common delays and the two axes through the best
    of them (121 of 1681 pairs), and on noise-free RLFF at ARX(4,5) takes the whole grid's
    separate pair (0, 15); an unknown search is refused."""
    from pilot_models.arx import NK_MAX, ArxData, choose_delays

    run = F.FitRun.from_frames(simulate(cfg, "RLFF", remnant=False, duration_s=30.0), cfg)
    fr = run.frames
    d = ArxData(run.u, fr[:, ch.F_T], fr[:, ch.E_Y], start=run.start, na_max=4,
                lags_ft=(0, NK_MAX + 4), lags_ey=(0, NK_MAX + 4), dt=run.dt)
    axes = choose_delays(d, 4, 5, search="axes")
    grid = choose_delays(d, 4, 5)
    assert (axes.model.nk_ft, axes.model.nk_ey) == (grid.model.nk_ft, grid.model.nk_ey) == (0, 15)
    i, j = np.indices(axes.vaf.shape)
    off = (i != j) & (i != 0) & (j != 0)  # off the diagonal and the axes through (0, 0)
    assert np.isfinite(grid.vaf[off]).any() and not np.isfinite(axes.vaf[off]).any()
    assert not axes.stable[off].any() and axes.stable[~off].any()
    with pytest.raises(ValueError, match="grid or axes"):
        choose_delays(d, 4, 5, search="diagonal")


@pytest.mark.parametrize(("arx", "model", "poorer"), [
    (76.2, 83.3, True),     # RLFF seed 0 at ARX(4,3), with remnant
    (82.7, 83.3, False),    # at ARX(4,5): 0.6 points, a tenth of what it leaves out
    (82.0, 83.3, True),     # 1.3 points
    (99.2, 100.0, True),    # noise-free RLFF at ARX(4,4)
    (99.99999, 100.0, False),  # at ARX(4,5): below the floor
    (float("-inf"), 90.0, True),
])
def test_when_the_arx_is_the_poorer_description(arx, model, poorer):
    assert F.arx_is_poorer(arx, model) is poorer


def test_bench_fit_tiny(cfg):
    """bench_fit's dict: both timings, the ratio, and the same answer both ways."""
    r = F.bench_fit(cfg, "RLFF", seed=0, duration_s=16.0, repeats=1)
    assert {"fit_s", "solve_s", "plain_scipy_python_s", "ratio", "samples"} <= set(r)
    assert r["fit_s"] > 0 and r["plain_scipy_python_s"] > 0
    assert r["ratio"] == pytest.approx(r["plain_scipy_python_s"] / r["solve_s"])
    assert r["ratio"] > 1.0
    assert r["samples"] == 1600 and r["max_param_difference"] < 0.05
    assert r["whole_ratio"] > 1.0 and r["whole_max_param_difference"] < 0.05


def test_compare_methods_tiny(cfg):
    """compare_methods' table; a fit that does not converge is counted out (the closed
    loop's on 15 s runs may not, within its evaluation limit)."""
    res = F.compare_methods(cfg, ["LFF"], [0, 1], ["pem", "closed"], duration_s=15.0)
    row = res["models"]["LFF"]
    assert row["truth"]["K_t_y"] == 1.0
    assert row["pem"]["converged"] == 2 and abs(row["pem"]["bias"]["K_t_y"]) < 0.1
    assert row["closed"]["converged"] in (1, 2)
    for m in ("pem", "closed"):
        assert set(row[m]["bias"]) == set(F.NAMES) == set(row[m]["spread"])


@pytest.mark.parametrize("with_threadpoolctl", [True, False])
def test_one_blas_thread_holds_every_openblas(monkeypatch, with_threadpoolctl):
    """Inside the fit's BLAS hold every OpenBLAS copy (numpy's and scipy's) runs one
    thread, through threadpoolctl or, without it, the libraries' own setters; after it,
    the counts are back."""
    import sys

    threadpoolctl = pytest.importorskip("threadpoolctl")
    import scipy.linalg  # noqa: F401 - scipy's copy loaded, so that it is listed

    def counts():
        return [i["num_threads"] for i in threadpoolctl.threadpool_info()
                if i.get("internal_api") == "openblas"]

    before = counts()
    if not with_threadpoolctl:
        monkeypatch.setitem(sys.modules, "threadpoolctl", None)
    with F.one_blas_thread():
        inside = counts()
    assert inside and all(n == 1 for n in inside)
    assert counts() == before


def test_delay_errors_come_from_the_profile_over_the_whole_delay_grid(cfg):
    """An FB run (no feedforward): the criterion is nearly flat along tau_e_y and K_t_phi
    trades against it. The reported standard error of tau_e_y is the likelihood-weighted
    spread over the whole n_ey grid at the chosen n_ephi, recomputed here pair by pair with
    full fits (within 30 %), and K_t_phi's holds at least the spread of its estimates
    along that profile. (With only the pairs the pattern search visited, tau_e_y's error
    was several times smaller than the spread of the estimates over seeds.)"""
    run = F.model_runs(cfg, "FB", [1], duration_s=30.0)[0]
    res = F.fit(run)
    assert res.converged
    nphi = res.delays_ticks["tau_e_phi_s"]
    ny0 = res.delays_ticks["tau_e_y_s"]
    prob = F.Problem([run], "pem", {}, noise={k: run.defaults[k] for k in F.NOISE})
    x0 = np.array([res.params[k] for k in F.CONTINUOUS])
    pts = {}
    for ns in (range(ny0, 41), range(ny0 - 1, -1, -1)):
        x = x0
        for n in ns:
            pt = F._solve(prob, x, n, nphi)
            pts[n] = pt
            x = pt.x
    n_all = np.array(sorted(pts))
    logc = np.log([pts[n].cost for n in n_all])
    w = np.exp(-0.5 * sum(prob.sizes) * (logc - logc.min()))
    w /= w.sum()
    tau = n_all * run.dt
    sd_tau = math.sqrt(w @ (tau - w @ tau) ** 2)
    ktp = np.array([pts[n].x[F.CONTINUOUS.index("K_t_phi")] for n in n_all])
    sd_ktp = math.sqrt(w @ (ktp - w @ ktp) ** 2)
    assert sd_tau > 3 * run.dt  # the valley is wide: several ticks
    assert res.stderr["tau_e_y_s"] == pytest.approx(sd_tau, rel=0.3)
    assert res.stderr["K_t_phi"] >= 0.9 * sd_ktp


def test_a_run_touching_its_stop_is_fitted_with_a_warning(cfg):
    """RFF seed 5 (60 s with remnant, the samples of ``lrsim headless --pilot RFF --seed
    5``): its stick touches the stop for 0.29 % of the window, too little to refuse, enough
    to double the spread of its estimates over seeds: the fit says so, with the share."""
    run = F.model_runs(cfg, "RFF", [5])[0]
    share = F.stop_share(run)
    smax = cfg.stick.max_deflection_rad
    ticks = int(np.sum(np.abs(run.frames[run.start:, ch.STICK]) >= smax * (1 - 1e-9)))
    assert 0 < ticks and share == pytest.approx(ticks / (run.n - run.start))
    assert share < F.MAX_AT_STOP
    res = F.fit(run)
    assert res.converged
    assert res.stop_contact == {run.name: share}
    assert any(f"touches its stop for {100 * share:.2f} %" in w and f"({ticks} ticks)" in w
               for w in res.warnings), res.warnings
    assert res.to_dict()["warnings"] == res.warnings
    clean = F.model_runs(cfg, "RFF", [0], duration_s=20.0)[0]
    assert F.stop_share(clean) == 0.0


def test_a_parameter_at_its_bound_is_warned(cfg, monkeypatch):
    """omega_nms's upper bound below the truth (12 rad/s): the fit ends at the bound, and
    the result says it is the bound, not an estimate."""
    monkeypatch.setitem(F.BOUNDS, "omega_nms", (1.0, 9.0))
    run = F.FitRun.from_frames(simulate(cfg, "LFF", remnant=False, duration_s=20.0), cfg)
    res = F.fit(run)
    assert res.params["omega_nms"] == pytest.approx(9.0)
    assert "omega_nms" in res.at_bounds
    assert any(w.startswith("omega_nms = 9 is at the bound") for w in res.warnings)


def test_the_ticks_at_the_stop_are_left_out_of_the_criterion(cfg):
    """RFF seed 5 touches its stop for 16 ticks: pem's residual leaves out those and the
    whitening filter's settling ticks after each (``settle_ticks``), the delay scan too.
    Fitted through them the run ended at omega_nms = 100 (the bound) and K_t_phi 1.99;
    without them it lands near Table 1's RFF set."""
    run = F.model_runs(cfg, "RFF", [5])[0]
    stop = F.stop_ticks(run)
    settle = F.settle_ticks(run)
    assert stop.sum() == 16 and 5 <= settle <= 30
    prob = F.Problem([run], "pem", {})
    left_out = F._dilate(stop, settle)[run.start:]
    assert prob.sizes == [run.n - run.start - int(left_out.sum())]
    x = prob.start_vector({**run.defaults, **F.truth_of(cfg, "RFF")})
    # the residual is the kept ticks of the whitened raw residual zeroed at the stop
    from pilot_models import fit_kernels as fk

    raw = np.where(stop, 0.0, prob.raw(x, 10, 25)[0])
    num, den = fk.remnant_whitener(run.defaults["omega_n"], run.defaults["zeta_n"], run.dt)
    want = fk.arma_filter(num, den, raw)[run.start:][~left_out]
    np.testing.assert_allclose(prob.residuals(x, 10, 25), want, rtol=0, atol=1e-15)
    # at the truth, no whitened residual after the stop stands out of the white rest
    e = prob.residuals(x, 10, 25)
    assert np.max(np.abs(e)) < 6 * e.std()
    res = F.fit(run)
    assert res.converged and "omega_nms" not in res.at_bounds
    assert res.params["omega_nms"] == pytest.approx(12.0, abs=2.0)
    assert abs(res.params["K_t_phi"] - 1.0) < 2 * res.stderr["K_t_phi"]
    assert f"({int(left_out.sum())} ticks in all)" in " ".join(res.warnings)


@pytest.mark.parametrize("method", ["pem", "open"])
def test_the_analytic_jacobian_is_the_forward_differences(cfg, method):
    """``Problem.jacobian`` from the pilot's structure against forward differences of whole
    simulations (the definition), away from the truth, with parameters fixed or free, a
    run whose stick touches its stop included (its ticks left out alike)."""
    for model, seed, fixed in (("RLFF", 0, {}), ("RFF", 5, {}),
                               ("FB", 1, {"omega_nms": 12.0, "K_t_phi": 0.3})):
        run = F.model_runs(cfg, model, [seed], duration_s=None if seed == 5 else 20.0)[0]
        prob = F.Problem([run], method, fixed)
        x = prob.start_vector({**run.defaults, **F.truth_of(cfg, model), "K_t_y": 0.6,
                               "K_e_y": 0.2, "T_e_y_s": 0.8})
        ja = prob.jacobian(x, 10, 25)
        jf = prob.forward_jacobian(x, 10, 25)
        assert ja.shape == jf.shape == (sum(prob.sizes), x.size)
        scale = np.abs(jf).max(axis=0)
        assert np.all(scale > 0)
        assert np.max(np.abs(ja - jf) / scale) < 5e-4, (model, method)


def test_a_parameter_near_its_bound_is_warned(cfg):
    """LFF seed 22 fits H_nms as an overdamped lag: zeta_nms 4.999 (bound 5) with a
    standard error of ~30, omega_nms 63 +- 400 (bound 100): least_squares keeps its
    iterates strictly inside the bounds, so neither is "at" them; within one standard
    error of a bound, both are flagged (they passed silently before)."""
    res = F.fit(F.model_runs(cfg, "LFF", [22])[0])
    assert res.params["zeta_nms"] > 4.99 and res.stderr["zeta_nms"] > 1.0
    assert {"omega_nms", "zeta_nms"} <= set(res.at_bounds)
    assert any(w.startswith("zeta_nms = 4.999 is within one standard error") and
               "of the bound 5 " in w for w in res.warnings), res.warnings
    # a plain run: nothing near a bound
    assert F.fit(F.model_runs(cfg, "RLFF", [0])[0]).at_bounds == []


def test_the_information_bound_is_what_pem_reaches_at_known_delays(cfg):
    """The Cramer-Rao bound (``information_bound``) is an information: four runs hold four
    times one run's, so their bound is half of one run's (1/sqrt(4)), with the delays
    known or unknown; and pem at the true delays reaches it: over 12 seeds the spread of
    its estimates is the bound within the uncertainty of a 12-sample spread (measured
    0.73-1.01 of it; 0.80-1.20 over 30 seeds of 60 s). Where a target is tighter than the
    bound, no estimator meets it reliably (the issue 14 note)."""
    truth = F.truth_of(cfg, "RFF")
    runs = F.model_runs(cfg, "RFF", range(12), duration_s=30)
    one = F.information_bound(runs[:1], truth)
    four = F.information_bound(runs[:4], truth)
    assert set(four) == set(F.CONTINUOUS)
    for k in F.CONTINUOUS:
        assert 0.9 * 2.0 <= one[k] / four[k] <= 1.1 * 2.0, (k, one[k], four[k])
    wide = F.information_bound(runs[:4], truth, delays=True)
    wide_one = F.information_bound(runs[:1], truth, delays=True)
    assert set(wide) == set(F.CONTINUOUS) | {"tau_e_y_s", "tau_e_phi_s"}
    for k in wide:
        assert 0.9 * 2.0 <= wide_one[k] / wide[k] <= 1.1 * 2.0, (k, wide_one[k], wide[k])
    fixed = {"tau_e_y_s": truth["tau_e_y_s"], "tau_e_phi_s": truth["tau_e_phi_s"]}
    est = {k: [] for k in F.CONTINUOUS}
    bound = {k: [] for k in F.CONTINUOUS}
    for r in runs:
        res = F.fit(r, fixed=fixed)
        assert res.converged
        b = F.information_bound([r], truth)
        for k in F.CONTINUOUS:
            est[k].append(res.params[k])
            bound[k].append(b[k])
    for k in F.CONTINUOUS:
        ratio = np.std(est[k], ddof=1) / np.median(bound[k])
        assert 0.5 <= ratio <= 1.6, (k, ratio)
    # the chance of an unbiased normal estimate within +-tol: erf(tol / (sd sqrt 2))
    assert F.within_chance(0.1, 0.1) == pytest.approx(0.682689, abs=1e-6)
    assert F.within_chance(0.05, 0.1) == pytest.approx(0.954500, abs=1e-6)


def test_the_information_bound_at_a_delay_of_zero_and_where_nothing_is_determined(cfg):
    """A true delay of 0 ticks takes the one-sided difference (not tick -1); a parameter
    the runs do not determine (noise-free data: no remnant, no noise model) gives inf."""
    truth = {**F.truth_of(cfg, "RFF"), "tau_e_y_s": 0.0}
    runs = F.model_runs(cfg, "RFF", range(1), duration_s=30)
    wide = F.information_bound(runs, truth, delays=True)
    assert all(math.isfinite(v) and v > 0 for v in wide.values()), wide
    run = F.FitRun.from_frames(simulate(cfg, "RFF", remnant=False, duration_s=30.0), cfg)
    flat = F.information_bound([run], F.truth_of(cfg, "RFF"))
    assert all(v == math.inf for v in flat.values()), flat
