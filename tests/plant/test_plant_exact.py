"""The exact ZOH step against closed-form solutions (SPEC §4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant import channels as ch
from plant.helicopter import Plant, disturbance_table, pack_plant
from plant.lti import expm, zoh
from plant.task import disturbance, disturbance_step


def _fly(cfg, sticks):
    plant = Plant.from_config(cfg)
    cur = plant.initial_frame()
    nxt = np.zeros_like(cur)
    rows = []
    for k, s in enumerate(sticks):
        plant.tick(k, cur, nxt, s)
        rows.append(cur.copy())
        cur, nxt = nxt, cur
    rows.append(cur.copy())
    return np.array(rows)


def _sines(cfg):
    d = cfg.disturbance
    w = np.array([2 * math.pi * n / d.period_s for n in d.harmonics])
    a = np.radians(d.gain * np.array(d.amplitudes))
    p = np.array(d.phases_rad)
    return w, a, p


def _dist_closed(cfg, t):
    """f_d, its integral from 0 and double integral from 0, at time t (closed form)."""
    w, a, p = _sines(cfg)
    f = np.sum(a * np.sin(w * t + p))
    i1 = np.sum(a * (np.cos(p) - np.cos(w * t + p)) / w)
    i2 = np.sum(a * (t * np.cos(p) / w - (np.sin(w * t + p) - np.sin(p)) / w**2))
    return f, i1, i2


def _u_closed(cfg, u, n):
    """phi_u, and the u-part of y_dot and y at t_n for held u_0..u_{n-1} (superposition)."""
    dt = cfg.timing.dt
    kphi, kcy = cfg.helicopter.K_c_phi, cfg.helicopter.K_c_y
    tn = n * dt
    t = np.arange(n) * dt
    phi_j = kphi * dt * np.concatenate([[0.0], np.cumsum(u[:-1])])
    ydot = kcy * math.fsum(phi_j * dt + kphi * u * dt * dt / 2)
    ramp = kphi * u * ((tn - t) * dt * dt / 2 - dt**3 / 3)
    y = kcy * math.fsum(phi_j * (tn - t) * dt - phi_j * dt * dt / 2 + ramp)
    return kphi * dt * math.fsum(u), ydot, y


@pytest.mark.parametrize("case", ["constant", "disturbance_only", "random"])
def test_step_matches_closed_form(cfg, case):
    n = 6000
    umax = cfg.stick.max_deflection_rad
    rng = np.random.default_rng(7)
    if case == "constant":
        sticks = np.full(n, 0.37 * umax)
    elif case == "disturbance_only":
        sticks = np.zeros(n)
    else:
        sticks = rng.uniform(-umax, umax, n)
    rows = _fly(cfg, sticks)
    u = cfg.stick.gain * sticks
    kcy = cfg.helicopter.K_c_y
    for k in (1, 17, 1000, 3333, n):
        tk = k * cfg.timing.dt
        f, i1, i2 = _dist_closed(cfg, tk)
        phi_u, ydot_u, y_u = _u_closed(cfg, u[:k], k)
        r = rows[k]
        assert r[ch.T] == pytest.approx(tk, abs=1e-12)
        np.testing.assert_allclose(r[ch.PHI_U], phi_u, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(r[ch.F_D], f, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(r[ch.PHI], phi_u + f, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(r[ch.Y_DOT], ydot_u + kcy * i1, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(r[ch.Y], y_u + kcy * i2, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(r[ch.Y_DDOT], kcy * r[ch.PHI], rtol=1e-15)
        assert r[ch.E_Y] == r[ch.F_T] - r[ch.Y]


def test_u_and_stick_recorded_and_clamped(cfg):
    smax = cfg.stick.max_deflection_rad
    rows = _fly(cfg, [0.5 * smax, 2.0 * smax, -3.0, float("nan")])
    assert rows[0, ch.STICK] == 0.5 * smax
    assert rows[1, ch.STICK] == smax
    assert rows[2, ch.STICK] == -smax
    assert rows[3, ch.STICK] == 0.0
    np.testing.assert_allclose(rows[1, ch.U], 0.8901179185171081, rtol=1e-12)
    np.testing.assert_allclose(rows[:4, ch.U], cfg.stick.gain * rows[:4, ch.STICK], rtol=0)


def test_u_acts_only_after_its_tick(cfg):
    """Frame k is the state at t_k: a stick at tick k changes frame k+1, not frame k."""
    a = _fly(cfg, [0.0, 0.0, 0.1, 0.0])
    b = _fly(cfg, [0.0, 0.0, 0.0, 0.0])
    state = [ch.PHI, ch.PHI_U, ch.Y, ch.Y_DOT, ch.E_Y]
    np.testing.assert_array_equal(a[:3][:, state], b[:3][:, state])
    assert a[3, ch.PHI_U] != b[3, ch.PHI_U]


def test_disturbance_step_against_quadrature(cfg):
    from scipy.integrate import quad

    p = pack_plant(cfg)
    dt = cfg.timing.dt
    for t0 in (0.0, 0.01, 12.34, 47.11, 59.99):
        i1, i2, f1 = disturbance_step(t0, p, 5)
        q1 = quad(lambda t: float(disturbance(t, cfg)), t0, t0 + dt, epsabs=1e-15)[0]
        q2 = quad(
            lambda s, t0=t0: quad(lambda r: float(disturbance(r, cfg)), t0, s, epsabs=1e-16)[0],
            t0,
            t0 + dt,
            epsabs=1e-16,
        )[0]
        assert i1 == pytest.approx(q1, abs=1e-14)
        assert i2 == pytest.approx(q2, abs=1e-15)
        assert f1 == pytest.approx(float(disturbance(t0 + dt, cfg)), abs=1e-14)


def test_disturbance_table_is_the_tick_terms(cfg):
    p = pack_plant(cfg)
    table = disturbance_table(p, 50)
    for k in (0, 7, 49):
        assert tuple(table[k]) == disturbance_step(k * cfg.timing.dt, p, 5)


def test_disturbance_std_and_gain(cfg):
    """K_dphi = 4 gives a standard deviation of 3.99 deg over the 55 s window (SPEC §3)."""
    t = np.arange(500, 6000) * cfg.timing.dt
    f = np.degrees(disturbance(t, cfg))
    assert np.std(f) == pytest.approx(3.9943, abs=5e-4)
    assert abs(np.mean(f)) < 1e-10
    assert cfg.disturbance.gain * cfg.disturbance.unit_std_deg == pytest.approx(3.9943, abs=1e-4)
    w, a, p = _sines(cfg)
    t5 = np.array([0.0, 1.234, 33.3])
    direct = np.array([np.sum(a * np.sin(w * x + p)) for x in t5])
    np.testing.assert_allclose(disturbance(t5, cfg), direct, rtol=0, atol=1e-15)


def test_expm_and_zoh_against_scipy():
    from scipy.linalg import expm as sp_expm

    rng = np.random.default_rng(1)
    for scale in (0.01, 1.0, 30.0):
        a = rng.normal(size=(4, 4)) * scale
        np.testing.assert_allclose(expm(a), sp_expm(a), rtol=1e-12, atol=1e-14)
    a = np.array([[0.0, 1.0], [-144.0, -4.8]])
    b = np.array([[0.0], [144.0]])
    ad, bd = zoh(a, b, 0.01)
    big = sp_expm(np.block([[a, b], [np.zeros((1, 3))]]) * 0.01)
    np.testing.assert_allclose(ad, big[:2, :2], rtol=1e-13)
    np.testing.assert_allclose(bd, big[:2, 2:], rtol=1e-13)
