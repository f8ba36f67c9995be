"""The target f_t of SPEC §2 and its analytic derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from plant.task import target


def test_target_landmarks(cfg):
    D, T = 121.92, 15.0
    f = target(np.array([0.0, 10.0, 17.5, 25.0, 30.0, 35.0, 42.5, 50.0, 60.0]), cfg)
    np.testing.assert_allclose(f[0], [0, 0, D / 2, D, D, D, D / 2, 0, 0], atol=1e-12)
    # peak speed 2.1875 D / T = 17.78 m/s = 34.6 kt at mid-reposition, zero at both ends
    assert f[1, 2] == pytest.approx(2.1875 * D / T, rel=1e-12)
    assert f[1, 2] == pytest.approx(17.78, abs=0.01)
    assert f[1, 6] == pytest.approx(-2.1875 * D / T, rel=1e-12)
    for j in (1, 2, 3):
        np.testing.assert_allclose(f[j, [0, 1, 3, 4, 5, 7, 8]], 0.0, atol=1e-12)


def test_derivatives_match_finite_differences(cfg):
    t = np.linspace(9.0, 52.0, 997)
    h = 1e-5
    f = target(t, cfg)
    fp = target(t + h, cfg)
    fm = target(t - h, cfg)
    for j in range(3):
        central = (fp[j] - fm[j]) / (2 * h)
        np.testing.assert_allclose(f[j + 1], central, rtol=1e-6, atol=1e-5 * 10**j)


def test_target_shape_and_scalar(cfg):
    assert target(17.5, cfg).shape == (4,)
    assert target(np.zeros((3, 2)), cfg).shape == (4, 3, 2)
