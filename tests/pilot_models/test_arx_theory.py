"""Eq. 19 by hand, and ARX models of noise-free model-pilot runs against it (SPEC §9)."""

from __future__ import annotations

import cmath

import numpy as np
import pytest

from pilot_models import theory as th
from pilot_models.arx import ArxData, choose_delays
from pilot_models.batch import simulate
from pilot_models.config import DEFAULT_SETS
from plant import channels as ch


def test_eq19_by_hand_at_two_rad_per_second(cfg):
    w = 2.0
    s = 2j
    h_nms = 144.0 / (s * s + 2 * 0.2 * 12 * s + 144.0)
    h_ephi = 2.5 * cmath.exp(-0.25 * s)
    h_ey = 0.15 * (s + 1) * cmath.exp(-0.1 * s)
    fb = h_ephi * h_ey * h_nms
    rlff = (s / 1.2 + h_ephi) * (s * s / 9.81 + h_ey) * h_nms
    assert th.theory_for(cfg, np.array([w]), "FB")[0] == pytest.approx(fb, rel=1e-12)
    assert th.theory_for(cfg, np.array([w]), "RLFF")[0] == pytest.approx(rlff, rel=1e-12)
    # the literal numbers: |Y_FB(2j)| = 2.5 * 0.15 * sqrt(5) * 144 / |140 + 9.6j|
    assert abs(fb) == pytest.approx(2.5 * 0.15 * 5**0.5 * 144 / abs(140 + 9.6j), rel=1e-12)
    for model in DEFAULT_SETS:
        p = th.PilotParameters.from_config(cfg, model)
        y_ft, y_ey = th.theory_parts(np.array([0.5, w, 7.0]), p)
        assert np.allclose(y_ft + y_ey, th.theory_ft_ey(np.array([0.5, w, 7.0]), p))


def test_parameters_can_be_given(cfg):
    p = th.PilotParameters.from_config(cfg, "FB").replace(K_t_y=1.0)
    w = np.array([1.0, 3.0])
    assert np.allclose(th.theory_ft_ey(w, p), th.theory_for(cfg, w, "LFF"))


def _fit(cfg, model):
    fr = simulate(cfg, model, remnant=False, seed=0)
    d = ArxData(fr[:, ch.U], fr[:, ch.F_T], fr[:, ch.E_Y], start=500, na_max=4,
                lags_ft=(0, 42), lags_ey=(0, 42))
    return choose_delays(d, 4, 3).model


@pytest.mark.parametrize("model", ["FB", "LFF"])
def test_arx43_of_noise_free_run_matches_eq19(cfg, model):
    """Within 2.5 dB and 8 deg over 0.3-6 rad/s (SPEC §9), delays by the documented rule."""
    m = _fit(cfg, model)
    assert m.stable and m.vaf > 99.9
    w = np.logspace(np.log10(0.3), np.log10(6.0), 60)
    est = th.arx_responses(m, w)[2]
    db, deg = th.mismatch(est, th.theory_for(cfg, w, model))
    assert db < 2.5 and deg < 8.0, (m.nk_ft, m.nk_ey, db, deg)


def test_rlff_has_no_stable_arx43_model(cfg):
    """SPEC §9: at n_b = 3, RLFF (f_t path ~ s^3 H_nms) has no stable ARX(4,3) model; that is
    the order, not a limit of ARX: see the next test."""
    m = _fit(cfg, "RLFF")
    assert not m.stable


@pytest.mark.parametrize("na, nb, vaf_min, tol_db, tol_deg", [
    (4, 5, 99.999, 0.1, 2.0),  # SPEC §9: VAF 100 %, 0.03 dB / 1.7 deg
    (5, 5, 99.999, 0.1, 2.0),  # the order the plateau rule picks for Fig. 8
])
def test_rlff_fits_arx_with_enough_b_coefficients(cfg, na, nb, vaf_min, tol_db, tol_deg):
    fr = simulate(cfg, "RLFF", remnant=False, seed=0)
    lags = (0, 40 + nb - 1)
    d = ArxData(fr[:, ch.U], fr[:, ch.F_T], fr[:, ch.E_Y], start=500, na_max=na,
                lags_ft=lags, lags_ey=lags)
    m = choose_delays(d, na, nb).model
    assert m.stable and m.vaf > vaf_min
    w = np.logspace(np.log10(0.3), np.log10(6.0), 60)
    db, deg = th.mismatch(th.arx_responses(m, w)[2], th.theory_for(cfg, w, "RLFF"))
    assert db < tol_db and deg < tol_deg, (m.nk_ft, m.nk_ey, db, deg)


def test_arx_response_includes_delays():
    from pilot_models.arx import ArxModel

    m = ArxModel(na=1, nb_ft=1, nb_ey=1, nk_ft=3, nk_ey=0, a=np.array([1.0, -0.5]),
                 b_ft=np.array([0.5]), b_ey=np.array([1.0]), cov=np.eye(3), sigma2=1.0,
                 rss=1.0, n_samples=10, dt=0.01)
    w = np.array([10.0])
    z = np.exp(1j * w * 0.01)
    y_ft, y_ey, y = th.arx_responses(m, w)
    assert y_ft[0] == pytest.approx(0.5 * z[0] ** -3 / (1 - 0.5 / z[0]))
    assert y_ey[0] == pytest.approx(1.0 / (1 - 0.5 / z[0]))
    assert y[0] == pytest.approx(y_ft[0] + y_ey[0])
