"""The task as pure functions of t: the target f_t (SPEC §2) and the roll disturbance f_dphi
(SPEC §3), with the closed-form derivatives and integrals the exact plant step needs.

Scalar kernels are numba functions over a packed parameter vector (built by ``pack_task``),
so the tick kernel and the batch kernel call the very same code; ``target`` and
``disturbance`` are the numpy-vectorised faces of the same kernels.
"""

from __future__ import annotations

import math

import numpy as np

from plant.config import PlantConfig
from plant.errors import ConfigError
from plant.jit import njit

# Packed task vector layout (float64):
#   [0] D  [1] T  [2] n_onsets  then n_onsets onsets, n_onsets directions,
#   then m = n_sines and m values each of: omega (rad/s), amplitude (rad), phase (rad), and the
#   per-tick constants of the exact step: cos(h), sin(h), cos(2h), sin(2h) with h = omega dt/2,
#   c1 = 2 a sin(h)/omega, c2 = a dt/omega, c3 = 2 a sin(h)/omega^2, the harmonic number n,
#   cos(phase), sin(phase); then omega_0 = 2 pi / T_m.
_D, _TREP, _NON = 0, 1, 2
_W, _A, _P, _CH, _SH, _C2H, _S2H, _C1, _C2, _C3, _N, _CP, _SP = range(13)
_PER_SINE = 13


def pack_task(cfg: PlantConfig, gain: float | None = None) -> np.ndarray:
    """The target and disturbance of ``cfg`` as one float64 vector for the kernels.

    ``gain`` overrides the disturbance gain K_dphi (deg) without rebuilding the config.
    """
    tg, d = cfg.target, cfg.disturbance
    dt = cfg.timing.dt
    k = d.gain if gain is None else gain
    w = [2.0 * math.pi * n / d.period_s for n in d.harmonics]
    a = [math.radians(k * amp) for amp in d.amplitudes]
    h = [wi * dt / 2.0 for wi in w]
    cols = [
        w,
        a,
        list(d.phases_rad),
        [math.cos(x) for x in h],
        [math.sin(x) for x in h],
        [math.cos(2.0 * x) for x in h],
        [math.sin(2.0 * x) for x in h],
        [2.0 * ai * math.sin(hi) / wi for ai, hi, wi in zip(a, h, w)],
        [ai * dt / wi for ai, wi in zip(a, w)],
        [2.0 * ai * math.sin(hi) / (wi * wi) for ai, hi, wi in zip(a, h, w)],
        [float(n) for n in d.harmonics],
        [math.cos(ph) for ph in d.phases_rad],
        [math.sin(ph) for ph in d.phases_rad],
    ]
    vec = [tg.distance_m, tg.reposition_s, float(len(tg.onsets_s))]
    vec += list(tg.onsets_s) + list(tg.directions)
    vec += [float(len(w))]
    for col in cols:
        vec += col
    vec.append(2.0 * math.pi / d.period_s)
    if any(not 0 < n < 256 for n in d.harmonics):
        raise ConfigError("disturbance.harmonics: each must be within 1..255")
    return np.asarray(vec, dtype=np.float64)


@njit(inline="always")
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


@njit(inline="always")
def target_at(t: float, q: np.ndarray, o: int = 0) -> tuple[float, float, float, float]:
    """f_t and its first three derivatives at time t (task vector at offset o of q)."""
    D = q[o + _D]
    T = q[o + _TREP]
    n = int(q[o + _NON])
    f = 0.0
    fd = 0.0
    fdd = 0.0
    fddd = 0.0
    for i in range(n):
        onset = q[o + 3 + i]
        sign = q[o + 3 + n + i]
        s, sd, sdd, sddd = smooth_step(t - onset, D, T)
        f += sign * s
        fd += sign * sd
        fdd += sign * sdd
        fddd += sign * sddd
    return f, fd, fdd, fddd


@njit(inline="always")
def _sines_base(q: np.ndarray, o: int) -> int:
    return o + 3 + 2 * int(q[o + _NON])


@njit(inline="always")
def disturbance_at(t: float, q: np.ndarray, o: int = 0) -> float:
    """f_dphi(t) in rad (task vector at offset o of q)."""
    b = _sines_base(q, o)
    m = int(q[b])
    b += 1
    f = 0.0
    for i in range(m):
        f += q[b + _A * m + i] * math.sin(q[b + _W * m + i] * t + q[b + _P * m + i])
    return f


@njit(inline="always")
def disturbance_step(t0: float, q: np.ndarray, o: int = 0) -> tuple[float, float, float]:
    """Over the tick [t0, t0 + dt]: I1 = int f_d dt, I2 = int int f_d (from t0), and f_d at the
    tick's end, in closed form.

    For a sin(th), th = w t + p, h = w dt / 2, mid = th0 + h:
    I1 = 2 a sin(h) sin(mid) / w,  I2 = a dt cos(th0) / w - 2 a sin(h) cos(mid) / w^2,
    f_d(t0 + dt) = a sin(th0 + 2h). The sines are harmonics n of omega_0 = 2 pi / T_m
    (Eq. 21), so sin/cos(th0) come from one sin/cos pair of omega_0 t0 by complex powers and
    angle addition with constants packed once: one pair of libm calls a tick, not 33.
    Harmonics above 255 would need more squarings: ``pack_task`` refuses them.
    The task vector sits at offset o of q (no slicing in the tick).
    """
    b = _sines_base(q, o)
    m = int(q[b])
    b += 1
    x = q[b + _PER_SINE * m] * t0
    # (cos, sin) of 2^j x, j = 0..7, by squaring: harmonics up to 255
    c0 = math.cos(x)
    s0 = math.sin(x)
    c1, s1 = c0 * c0 - s0 * s0, 2.0 * c0 * s0
    c2, s2 = c1 * c1 - s1 * s1, 2.0 * c1 * s1
    c3, s3 = c2 * c2 - s2 * s2, 2.0 * c2 * s2
    c4, s4 = c3 * c3 - s3 * s3, 2.0 * c3 * s3
    c5, s5 = c4 * c4 - s4 * s4, 2.0 * c4 * s4
    c6, s6 = c5 * c5 - s5 * s5, 2.0 * c5 * s5
    c7, s7 = c6 * c6 - s6 * s6, 2.0 * c6 * s6
    pc = (c0, c1, c2, c3, c4, c5, c6, c7)
    ps = (s0, s1, s2, s3, s4, s5, s6, s7)
    i1 = 0.0
    i2 = 0.0
    f1 = 0.0
    for i in range(m):
        n = int(q[b + _N * m + i])
        cn = 1.0
        sn = 0.0
        j = 0
        while n:
            if n & 1:
                cn, sn = cn * pc[j] - sn * ps[j], cn * ps[j] + sn * pc[j]
            n >>= 1
            j += 1
        cp = q[b + _CP * m + i]
        sp = q[b + _SP * m + i]
        s0 = sn * cp + cn * sp
        c0 = cn * cp - sn * sp
        ch = q[b + _CH * m + i]
        sh = q[b + _SH * m + i]
        s_mid = s0 * ch + c0 * sh
        c_mid = c0 * ch - s0 * sh
        i1 += q[b + _C1 * m + i] * s_mid
        i2 += q[b + _C2 * m + i] * c0 - q[b + _C3 * m + i] * c_mid
        f1 += q[b + _A * m + i] * (s0 * q[b + _C2H * m + i] + c0 * q[b + _S2H * m + i])
    return i1, i2, f1


@njit(inline="always")
def _target_vec(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    out = np.empty((4, t.size))
    for j in range(t.size):
        f, fd, fdd, fddd = target_at(t[j], q)
        out[0, j] = f
        out[1, j] = fd
        out[2, j] = fdd
        out[3, j] = fddd
    return out


@njit(inline="always")
def _disturbance_vec(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    out = np.empty(t.size)
    for j in range(t.size):
        out[j] = disturbance_at(t[j], q)
    return out


def target(t: np.ndarray | float, cfg: PlantConfig) -> np.ndarray:
    """f_t, f_t', f_t'', f_t''' at times t: an array of shape (4, *t.shape)."""
    ta = np.asarray(t, dtype=np.float64)
    return _target_vec(ta.ravel(), pack_task(cfg)).reshape((4,) + ta.shape)


def disturbance(t: np.ndarray | float, cfg: PlantConfig, gain: float | None = None) -> np.ndarray:
    """f_dphi(t) in rad, same shape as t."""
    ta = np.asarray(t, dtype=np.float64)
    return _disturbance_vec(ta.ravel(), pack_task(cfg, gain)).reshape(ta.shape)


def disturbance_rate_terms(cfg: PlantConfig) -> tuple[tuple[float, float, float], ...]:
    """(a*omega, omega, phase) of each sine of f_dphi (Eq. 21), for ``disturbance_rate``."""
    d = cfg.disturbance
    out = []
    for n, amp, ph in zip(d.harmonics, d.amplitudes, d.phases_rad):
        w = 2.0 * math.pi * n / d.period_s
        a = math.radians(d.gain * amp)
        out.append((a * w, w, ph))
    return tuple(out)


def disturbance_rate(t: float, terms: tuple[tuple[float, float, float], ...]) -> float:
    """d f_dphi / dt at t (rad/s): sum a w cos(w t + p), analytic."""
    s = 0.0
    for aw, w, ph in terms:
        s += aw * math.cos(w * t + ph)
    return s
