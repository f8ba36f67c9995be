"""SPEC §7: the remnant's white noise is a spectral density (its level does not move with the
tick rate), and its calibrated value makes var(n)/var(u) 15 % on average over the models."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import solve_discrete_lyapunov

from pilot_models.model_pilot import pack_pilot
from pilot_models.remnant import (
    MODELS,
    calibrate,
    continuous_variance,
    mean_ratio,
    noise_std,
    ratios,
    with_intensity,
)
from plant.lti import remnant_filter, zoh


def test_continuous_variance_is_the_integral_of_eq20(cfg):
    """q * (1/2pi) * integral of |H_n(jw)|^2 over all w, by quadrature of Eq. 20 itself."""
    r = cfg.remnant

    def h2(w):
        s = 1j * w
        h = r.K_n * r.omega_n**3 / ((s * s + 2 * r.zeta_n * r.omega_n * s + r.omega_n**2)
                                    * (s + r.omega_n))
        return abs(h) ** 2

    integral = 2.0 * quad(h2, 0.0, np.inf, limit=200)[0]
    assert continuous_variance(cfg) == pytest.approx(r.intensity * integral / (2 * math.pi),
                                                     rel=1e-7)


@pytest.mark.parametrize("rate", [100.0, 200.0])
def test_held_noise_variance_does_not_depend_on_the_rate(cfg, rate):
    """The kernels' H_n step with the per-tick draw N(0, 1) scaled by sqrt(q / dt): var(n)
    (discrete Lyapunov of the packed vector) is the continuous value within 0.1 %."""
    c = cfg.replace(**{"timing.rate_hz": rate})
    q = pack_pilot(c, "FB", True)
    ad, bd, cc = q[15:24].reshape(3, 3), q[24:27].reshape(3, 1), q[27]
    a, b, _ = remnant_filter(c.remnant.K_n, c.remnant.omega_n, c.remnant.zeta_n)
    ad0, bd0 = zoh(a, b, c.timing.dt)
    assert np.array_equal(ad, ad0)
    np.testing.assert_allclose(bd, bd0 * math.sqrt(c.remnant.intensity * rate), rtol=1e-14)
    var = cc * cc * solve_discrete_lyapunov(ad, bd @ bd.T)[0, 0]
    assert var == pytest.approx(continuous_variance(c), rel=1e-3)


def test_unit_variance_per_tick_is_intensity_dt():
    for rate in (60.0, 100.0, 200.0, 1000.0, 144.0):
        assert noise_std(1.0 / rate, 1.0 / rate) == 1.0  # exactly: old run files rely on it
    assert noise_std(0.02, 0.01) == pytest.approx(math.sqrt(2.0), rel=1e-15)


@pytest.mark.parametrize("rate", [100.0, 200.0])
def test_calibrated_share_is_15_percent(cfg, rate):
    """Mean over the four models (each the mean of seeds 0..9) of var(n)/var(u) over the
    measurement window at K_dphi = 4: 15 % within 0.13-0.17, at 100 Hz and at 200 Hz."""
    c = cfg.replace(**{"timing.rate_hz": rate})
    assert c.disturbance.gain == 4.0
    per = ratios(c, range(10))
    assert set(per) == set(MODELS) and all(len(v) == 10 for v in per.values())
    assert 0.13 <= mean_ratio(per) <= 0.17, {m: np.mean(v) for m, v in per.items()}
    for v in per.values():  # every model's share is of the paper's size too
        assert 0.10 <= np.mean(v) <= 0.20


def test_configured_intensity_is_the_calibration(cfg):
    """The value in default.yaml is what ``lrsim calibrate remnant`` finds (seeds
    0..199), and at it the measure is 15 %; the old unit variance per tick gave 9.4 %."""
    cal = calibrate(cfg)
    assert cal.mean_ratio == pytest.approx(0.15, abs=1e-5)
    assert cal.intensity == pytest.approx(cfg.remnant.intensity, rel=2e-3)
    assert cal.seeds == 200 and cal.rate_hz == 100.0 and cal.disturbance_gain == 4.0
    old = mean_ratio(ratios(with_intensity(cfg, 0.01), range(200)))
    assert old == pytest.approx(0.094, abs=0.002)


def test_calibration_command(capsys):
    from app.cli import main

    assert main(["calibrate", "remnant", "--seeds", "3", "--json"]) == 0
    import json

    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["mean_ratio"] == pytest.approx(0.15, abs=1e-5) and res["seeds"] == 3
    assert set(res["per_model"]) == set(MODELS)
