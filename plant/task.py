"""The task as pure functions of t: the target f_t (SPEC §2) and the roll disturbance f_dphi
(SPEC §3), with the closed-form derivatives and integrals the exact plant step needs.

Scalar kernels are numba functions over a packed parameter vector (built by ``pack_task``),
so the tick kernel and the batch kernel call the very same code; ``target`` and
``disturbance`` are the numpy-vectorised faces of the same kernels.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from app.config import Config

# Packed task vector layout (float64):
#   [0] D  [1] T  [2] n_onsets  then n_onsets onsets, n_onsets directions,
#   then n_sines, n_sines omegas (rad/s), n_sines amplitudes (rad), n_sines phases (rad).
_D, _TREP, _NON = 0, 1, 2


def pack_task(cfg: Config, gain: float | None = None) -> np.ndarray:
    """The target and disturbance of ``cfg`` as one float64 vector for the kernels.

    ``gain`` overrides the disturbance gain K_dphi (deg) without rebuilding the config.
    """
    tg, d = cfg.target, cfg.disturbance
    k = d.gain if gain is None else gain
    w = [2.0 * math.pi * n / d.period_s for n in d.harmonics]
    a = [math.radians(k * amp) for amp in d.amplitudes]
    vec = [tg.distance_m, tg.reposition_s, float(len(tg.onsets_s))]
    vec += list(tg.onsets_s) + list(tg.directions)
    vec += [float(len(w))] + w + a + list(d.phases_rad)
    return np.asarray(vec, dtype=np.float64)


@njit(cache=True)
def smooth_step(tau: float, D: float, T: float) -> tuple[float, float, float, float]:
    """s(tau) = D (35x^4 - 84x^5 + 70x^6 - 20x^7), x = clip(tau/T, 0, 1), and its first three
    time derivatives (zero outside the reposition)."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if tau >= T:
        return D, 0.0, 0.0, 0.0
    x = tau / T
    x2 = x * x
    x3 = x2 * x
    x4 = x3 * x
    s = D * x4 * (35.0 - 84.0 * x + 70.0 * x2 - 20.0 * x3)
    # d/dx: 140x^3 - 420x^4 + 420x^5 - 140x^6 = 140 x^3 (1 - x)^3
    om = 1.0 - x
    om2 = om * om
    sd = D * 140.0 * x3 * om2 * om / T
    # d2/dx2: 420 x^2 (1-x)^2 (1 - 2x)
    sdd = D * 420.0 * x2 * om2 * (1.0 - 2.0 * x) / (T * T)
    # d3/dx3: 840 x (1-x) (5x^2 - 5x + 1)
    sddd = D * 840.0 * x * om * (5.0 * x2 - 5.0 * x + 1.0) / (T * T * T)
    return s, sd, sdd, sddd


@njit(cache=True)
def target_at(t: float, q: np.ndarray) -> tuple[float, float, float, float]:
    """f_t and its first three derivatives at time t."""
    D = q[_D]
    T = q[_TREP]
    n = int(q[_NON])
    f = 0.0
    fd = 0.0
    fdd = 0.0
    fddd = 0.0
    for i in range(n):
        onset = q[3 + i]
        sign = q[3 + n + i]
        s, sd, sdd, sddd = smooth_step(t - onset, D, T)
        f += sign * s
        fd += sign * sd
        fdd += sign * sdd
        fddd += sign * sddd
    return f, fd, fdd, fddd


@njit(cache=True)
def _sines_base(q: np.ndarray) -> int:
    return 3 + 2 * int(q[_NON])


@njit(cache=True)
def disturbance_at(t: float, q: np.ndarray) -> float:
    """f_dphi(t) in rad."""
    b = _sines_base(q)
    m = int(q[b])
    f = 0.0
    for i in range(m):
        f += q[b + 1 + m + i] * math.sin(q[b + 1 + i] * t + q[b + 1 + 2 * m + i])
    return f


@njit(cache=True)
def disturbance_integrals(t0: float, h: float, q: np.ndarray) -> tuple[float, float]:
    """Closed-form I1 = int_{t0}^{t0+h} f_d dt and I2 = int_{t0}^{t0+h} int_{t0}^{s} f_d dr ds.

    For a sin(w t + p): I1 = a (cos th0 - cos th1) / w and
    I2 = a (h cos th0 / w - (sin th1 - sin th0) / w^2), th = w t + p; the differences are
    written with half-angle products to keep their precision.
    """
    b = _sines_base(q)
    m = int(q[b])
    i1 = 0.0
    i2 = 0.0
    for i in range(m):
        w = q[b + 1 + i]
        a = q[b + 1 + m + i]
        p = q[b + 1 + 2 * m + i]
        th0 = w * t0 + p
        half = 0.5 * w * h
        sh = math.sin(half)
        mid = th0 + half
        # cos th0 - cos th1 = 2 sin(mid) sin(half);  sin th1 - sin th0 = 2 cos(mid) sin(half)
        i1 += a * 2.0 * math.sin(mid) * sh / w
        i2 += a * (h * math.cos(th0) / w - 2.0 * math.cos(mid) * sh / (w * w))
    return i1, i2


@njit(cache=True)
def _target_vec(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    out = np.empty((4, t.size))
    for j in range(t.size):
        f, fd, fdd, fddd = target_at(t[j], q)
        out[0, j] = f
        out[1, j] = fd
        out[2, j] = fdd
        out[3, j] = fddd
    return out


@njit(cache=True)
def _disturbance_vec(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    out = np.empty(t.size)
    for j in range(t.size):
        out[j] = disturbance_at(t[j], q)
    return out


def target(t: np.ndarray | float, cfg: Config) -> np.ndarray:
    """f_t, f_t', f_t'', f_t''' at times t: an array of shape (4, *t.shape)."""
    ta = np.asarray(t, dtype=np.float64)
    return _target_vec(ta.ravel(), pack_task(cfg)).reshape((4,) + ta.shape)


def disturbance(t: np.ndarray | float, cfg: Config, gain: float | None = None) -> np.ndarray:
    """f_dphi(t) in rad, same shape as t."""
    ta = np.asarray(t, dtype=np.float64)
    return _disturbance_vec(ta.ravel(), pack_task(cfg, gain)).reshape(ta.shape)
