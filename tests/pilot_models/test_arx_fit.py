"""ARX identification: exact recovery, unbiasedness within the standard errors, the VAF of
Eq. 22 from the simulated output, and the fast path against the direct fit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from pilot_models.arx import (
    ArxData,
    fit_arx,
    fit_lstsq_loop,
    schur_stable,
    simulate,
    simulate_lfilter,
    vaf,
)

A = np.array([1.0, -1.2, 0.5])
B_FT = np.array([0.3, 0.1])
B_EY = np.array([0.5, -0.2, 0.1])
NK = (2, 5)


def _system(n: int, seed: int, noise: float = 0.0):
    """u from A u = q^-2 B_ft f_t + q^-5 B_ey e_y + eps, white inputs and white eps."""
    rng = np.random.default_rng(seed)
    f_t = rng.standard_normal(n)
    e_y = rng.standard_normal(n)
    eps = noise * rng.standard_normal(n)
    rhs = np.zeros(n)
    rhs[NK[0]:] += lfilter(B_FT, [1.0], f_t)[: n - NK[0]]
    rhs[NK[1]:] += lfilter(B_EY, [1.0], e_y)[: n - NK[1]]
    u = lfilter([1.0], A, rhs + eps)
    return u, f_t, e_y


TRUE = np.concatenate([A[1:], B_FT, B_EY])


def test_noise_free_system_is_recovered_exactly():
    u, f_t, e_y = _system(3000, 1)
    m = fit_arx(u, f_t, e_y, 2, (2, 3), NK)
    assert np.max(np.abs(m.theta - TRUE)) < 1e-8
    assert m.stable and m.vaf > 100 - 1e-10
    d = ArxData(u, f_t, e_y, na_max=4, lags_ft=(0, 8), lags_ey=(0, 8))
    m2 = d.fit(2, (2, 3), NK)
    assert np.max(np.abs(m2.theta - TRUE)) < 1e-8
    # the plain Python-built regressor gives the same numbers
    th = fit_lstsq_loop(u, f_t, e_y, 2, 3, NK, start=7)
    m3 = fit_arx(u, f_t, e_y, 2, 3, NK, start=7)
    assert np.allclose(th, m3.theta, atol=1e-10)


def test_estimates_are_unbiased_within_their_standard_errors():
    """z = (theta_hat - theta) / se over 200 seeds: mean ~ 0, sd ~ 1, ~95 % within 2 se.
    Tolerances are > 4 standard errors of each statistic (false alarm < 1e-4)."""
    z = []
    for seed in range(200):
        u, f_t, e_y = _system(1500, 100 + seed, noise=0.5)
        m = fit_arx(u, f_t, e_y, 2, (2, 3), NK, with_vaf=False)
        z.append((m.theta - TRUE) / m.stderr)
    z = np.array(z)
    assert np.all(np.abs(z.mean(axis=0)) < 0.3)  # sd of a mean of 200 z: 0.071
    assert np.all(np.abs(z.std(axis=0) - 1.0) < 0.25)
    inside = np.mean(np.abs(z) < 2.0)
    assert abs(inside - 0.9545) < 0.03  # sd over 1400 draws: 0.0056


def test_vaf_is_from_the_simulated_output_not_the_prediction():
    """u is a slow random walk unrelated to the inputs: the one-step prediction of any ARX
    with n_a >= 1 is ~100 %, the model simulated from f_t and e_y explains almost nothing."""
    rng = np.random.default_rng(7)
    n = 4000
    u = np.cumsum(rng.standard_normal(n)) * 0.01
    f_t = rng.standard_normal(n)
    e_y = rng.standard_normal(n)
    m = fit_arx(u, f_t, e_y, 2, 2, (1, 1))
    phi_pred = -m.a[1] * u[1:-1] - m.a[2] * u[:-2]
    pred = phi_pred + m.b_ft[0] * f_t[1:-1] + m.b_ft[1] * f_t[:-2]
    pred += m.b_ey[0] * e_y[1:-1] + m.b_ey[1] * e_y[:-2]
    assert vaf(u[2:], pred) > 99.0
    assert m.vaf < 30.0
    u_hat = simulate(m.a, m.b_ft, m.b_ey, 1, 1, f_t, e_y)
    assert m.vaf == pytest.approx(vaf(u[2:], u_hat[2:]), abs=1e-9)


def test_simulation_kernel_matches_lfilter():
    rng = np.random.default_rng(3)
    f_t, e_y = rng.standard_normal(500), rng.standard_normal(500)
    for nk in ((0, 0), (3, 7), (12, 1)):
        a = np.array([1.0, -0.9, 0.2])
        b1, b2 = rng.standard_normal(3), rng.standard_normal(2)
        got = simulate(a, b1, b2, *nk, f_t, e_y)
        assert np.allclose(got, simulate_lfilter(a, b1, b2, *nk, f_t, e_y), atol=1e-12)


def test_schur_stability_agrees_with_roots():
    rng = np.random.default_rng(5)
    for _ in range(500):
        n = rng.integers(1, 9)
        a = np.concatenate([[1.0], rng.uniform(-1.5, 1.5, n)])
        roots_ok = bool(np.all(np.abs(np.roots(a)) < 1.0))
        if abs(np.max(np.abs(np.roots(a))) - 1.0) < 1e-9:
            continue
        assert schur_stable(a) == roots_ok
    assert not fit_arx(*_unstable(), 1, 1, (0, 0)).stable


def _unstable():
    n = 400
    rng = np.random.default_rng(0)
    f_t, e_y = rng.standard_normal(n), rng.standard_normal(n)
    u = lfilter([1.0], [1.0, -1.05], f_t + e_y)
    return u, f_t, e_y


def test_fast_path_matches_direct_fit_on_pilot_like_data():
    """Smooth inputs (strongly collinear lags): R-factor fits agree with direct QR fits."""
    t = np.arange(6000) * 0.01
    rng = np.random.default_rng(2)
    f_t = np.sin(0.3 * t) + 0.5 * np.sin(1.1 * t)
    e_y = lfilter([0.05], [1.0, -0.95], rng.standard_normal(6000))
    u = lfilter([0.0, 0.02, 0.01], [1.0, -1.5, 0.6], f_t) + lfilter([0.3], [1.0, -0.5], e_y)
    d = ArxData(u, f_t, e_y, start=500, na_max=6, lags_ft=(0, 20), lags_ey=(0, 20))
    for na, nb, nk in ((4, 3, (5, 2)), (2, 1, (0, 0)), (6, 6, (10, 14))):
        fast, ref = d.fit(na, nb, nk), fit_arx(u, f_t, e_y, na, nb, nk, start=500)
        assert fast.vaf == pytest.approx(ref.vaf, abs=1e-6)
        assert np.allclose(fast.theta, ref.theta, rtol=1e-5, atol=1e-7)
        assert np.allclose(fast.stderr, ref.stderr, rtol=1e-4)


def test_bad_arguments():
    u, f_t, e_y = _system(100, 0)
    with pytest.raises(ValueError):
        fit_arx(u, f_t, e_y, 2, 2, (1, 1), start=1)
    with pytest.raises(ValueError):
        fit_arx(u[:5], f_t[:5], e_y[:5], 2, 2, (1, 1))
    with pytest.raises(ValueError):
        fit_arx(u, f_t[:50], e_y, 2, 2, (1, 1))
