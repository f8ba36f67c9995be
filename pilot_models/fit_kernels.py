"""Simulation kernels of the pilot-model fit (``pilot_models.fit``), with plain-Python twins.

A candidate parameter set is a packed pilot vector (``pilot_models.model_pilot.pack_pilot``'s
layout, remnant off) built by ``candidate``; both kernels run the model pilot's own
``pilot_read_impl``, so a fitted set flies exactly as it was fitted.

* ``open_loop_u``: the pilot fed the *recorded* frames (its inputs e_y, its derivatives,
  phi, f_t'' and f_t''' as measured); its wanted u, passed through the stick's clamp.
* ``closed_loop_u``: the whole loop, pilot and helicopter (``plant.helicopter.tick_core``),
  simulated from the external signals alone: the target (from the plant vector) and the
  roll disturbance (its table of per-tick terms). The remnant cannot touch these inputs.

``open_loop_u_py`` and ``closed_loop_u_py`` are the same computations in plain Python
(floats and lists; no numba, no numpy in the tick loop): the twins a test holds the kernels
to, and the slow alternative that ``pilot_models.fit.bench_fit`` times.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from pilot_models.fit_names import DELAYS as DELAYS  # re-exported
from pilot_models.fit_names import NAMES as NAMES
from pilot_models.model_pilot import (
    _GAIN,
    _KEPHI,
    _KEY,
    _KTPHI,
    _KTY,
    _NEPHI,
    _NEY,
    _NMS_A,
    _NMS_B,
    _REM,
    _TEY,
    pilot_read_impl,
    state_size,
)
from plant import channels as ch
from plant.helicopter import _DT, _KCY, _SGAIN, _SMAX, clamp_stick, reset_impl, tick_core
from plant.jit import njit
from plant.lti import second_order, zoh


@lru_cache(maxsize=256)
def nms_matrices(omega: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The exact zero-order-hold step of H_nms (as ``pack_pilot`` computes it, bit for bit:
    a fitted set flies as it was fitted; cached: a fit's differences keep omega and zeta
    for most columns). Read only. (A closed form was tried: the same to 1e-14, not bit
    for bit, and no faster in a whole fit.)"""
    a, b, _ = second_order(omega, zeta)
    ad, bd = zoh(a, b, dt)
    ad.flags.writeable = False
    bd.flags.writeable = False
    return ad, bd


def candidate(base: np.ndarray, values: dict[str, float], n_ey: int, n_ephi: int,
              dt: float, K_c_y_inverse: float, K_c_phi_inverse: float) -> np.ndarray:
    """A packed pilot vector: ``base`` (from ``pack_pilot``) with the given parameter values
    (every name of ``NAMES`` except the delays) and delays in ticks; remnant off."""
    q = base.copy()
    q[_KTY] = values["K_t_y"] / K_c_y_inverse
    q[_KTPHI] = values["K_t_phi"] / K_c_phi_inverse
    q[_KEY] = values["K_e_y"]
    q[_TEY] = values["T_e_y_s"]
    q[_KEPHI] = values["K_e_phi"]
    q[_NEY] = float(n_ey)
    q[_NEPHI] = float(n_ephi)
    q[_REM] = 0.0
    ad, bd = nms_matrices(float(values["omega_nms"]), float(values["zeta_nms"]), float(dt))
    q[_NMS_A : _NMS_A + 4] = ad.ravel()
    q[_NMS_B : _NMS_B + 2] = bd.ravel()
    return q


@njit
def open_loop_u(frames: np.ndarray, q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """u of the pilot ``q`` reading the recorded ``frames`` (n, N_CHANNELS), clamped at the
    stick's stop as the plant does (plant vector ``p``)."""
    n = frames.shape[0]
    out = np.empty(n)
    s = np.zeros(state_size(q))
    fr = np.empty(frames.shape[1])
    for k in range(n):
        for j in range(frames.shape[1]):
            fr[j] = frames[k, j]
        stick = pilot_read_impl(fr, s, q, 0.0)
        out[k] = p[_SGAIN] * clamp_stick(stick, p[_SMAX])
    return out


@njit
def closed_loop_u(p: np.ndarray, q: np.ndarray, d: np.ndarray, n: int) -> np.ndarray:
    """u of the closed loop of pilot ``q`` and the helicopter ``p`` (target and disturbance
    included), from the disturbance table ``d``; no remnant. The batch kernel's loop,
    keeping only u."""
    out = np.empty(n)
    cur = np.zeros(ch.N_CHANNELS)
    nxt = np.zeros(ch.N_CHANNELS)
    s = np.zeros(state_size(q))
    reset_impl(cur, p)
    for k in range(n):
        stick = pilot_read_impl(cur, s, q, 0.0)
        tick_core(k, cur, nxt, stick, p, d[k, 0], d[k, 1], d[k, 2])
        out[k] = cur[ch.U]
        for j in range(ch.N_CHANNELS):
            cur[j] = nxt[j]
    return out


# ----------------------------------------------------------------------- plain Python twins


class _PyPilot:
    """The model pilot of ``pilot_read_impl`` in plain Python (no remnant)."""

    def __init__(self, q: np.ndarray) -> None:
        qq = [float(x) for x in q]
        self.kty, self.ktphi, self.key, self.tey, self.kephi = (
            qq[_KTY], qq[_KTPHI], qq[_KEY], qq[_TEY], qq[_KEPHI])
        self.ney, self.nephi = int(qq[_NEY]), int(qq[_NEPHI])
        self.a = qq[_NMS_A : _NMS_A + 4]
        self.b = qq[_NMS_B : _NMS_B + 2]
        self.gain = qq[_GAIN]
        self.ring_a = [0.0] * (self.ney + 1)
        self.ring_ad = [0.0] * (self.ney + 1)
        self.ring_e = [0.0] * (self.nephi + 1)
        self.x0 = self.x1 = 0.0
        self.k = 0

    def read(self, e_y, e_y_dot, e_y_ddot, f_ddot, f_dddot, phi) -> float:
        k = self.k
        ly, lphi = self.ney + 1, self.nephi + 1
        self.ring_a[k % ly] = self.key * (self.tey * e_y_dot + e_y)
        self.ring_ad[k % ly] = self.key * (self.tey * e_y_ddot + e_y_dot)
        phi_t = self.kty * f_ddot + self.ring_a[(k + 1) % ly]
        phi_t_dot = self.kty * f_dddot + self.ring_ad[(k + 1) % ly]
        self.ring_e[k % lphi] = phi_t - phi
        u_c = self.ktphi * phi_t_dot + self.kephi * self.ring_e[(k + 1) % lphi]
        x0, x1 = self.x0, self.x1
        a, b = self.a, self.b
        self.x0 = a[0] * x0 + a[1] * x1 + b[0] * u_c
        self.x1 = a[2] * x0 + a[3] * x1 + b[1] * u_c
        self.k = k + 1
        return x0 / self.gain


def _clamp(stick: float, smax: float) -> float:
    if stick != stick:
        return 0.0
    return smax if stick > smax else (-smax if stick < -smax else stick)


def open_loop_u_py(frames: np.ndarray, q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``open_loop_u`` in plain Python."""
    pilot = _PyPilot(q)
    gain, smax = float(p[_SGAIN]), float(p[_SMAX])
    cols = [ch.E_Y, ch.F_T_DOT, ch.Y_DOT, ch.F_T_DDOT, ch.Y_DDOT, ch.F_T_DDDOT, ch.PHI]
    out = []
    for row in frames[:, cols].tolist():
        e, ftd, yd, ftdd, ydd, ftddd, phi = row
        stick = pilot.read(e, ftd - yd, ftdd - ydd, ftdd, ftddd, phi)
        out.append(gain * _clamp(stick, smax))
    return np.array(out)


def closed_loop_u_py(p: np.ndarray, q: np.ndarray, target: np.ndarray, d: np.ndarray,
                     f_d0: float, n: int) -> np.ndarray:
    """``closed_loop_u`` in plain Python: the same pilot, the helicopter's exact step (SPEC
    §4) written out; ``target`` holds f_t and its three derivatives at every tick's time
    (n + 1 rows, ``plant.task.target``), ``d`` the disturbance table, ``f_d0`` f_dphi(0)."""
    pilot = _PyPilot(q)
    dt, kcphi, kcy = float(p[_DT]), float(p[1]), float(p[_KCY])
    smax, gain = float(p[_SMAX]), float(p[_SGAIN])
    tg = target.tolist()
    dd = d.tolist()
    phi_u = y = y_dot = 0.0
    f_d = float(f_d0)
    out = []
    for k in range(n):
        f, fd, fdd, fddd = tg[k]
        phi = phi_u + f_d
        stick = pilot.read(f - y, fd - y_dot, fdd - kcy * phi, fdd, fddd, phi)
        u = gain * _clamp(stick, smax)
        out.append(u)
        i1, i2, f_d1 = dd[k]
        ru = kcphi * u
        y_new = y + y_dot * dt + kcy * (0.5 * phi_u * dt * dt + ru * dt * dt * dt / 6.0 + i2)
        y_dot = y_dot + kcy * (phi_u * dt + 0.5 * ru * dt * dt + i1)
        y = y_new
        phi_u = phi_u + ru * dt
        f_d = f_d1
    return np.array(out)


def ticks_of(tau_s: float, dt: float) -> int:
    """A delay in whole ticks (rounded)."""
    return int(math.floor(tau_s / dt + 0.5))


@njit
def ar_filter(a: np.ndarray, r: np.ndarray) -> np.ndarray:
    """e_k = r_k + a_1 r_(k-1) + ... + a_P r_(k-P) (zero before sample 0): the inverse of
    the AR noise model 1 / (1 + a_1 q^-1 + ... + a_P q^-P), i.e. the prediction error."""
    n = r.shape[0]
    m = a.shape[0]
    out = np.empty(n)
    for k in range(n):
        acc = r[k]
        for j in range(min(m, k)):
            acc += a[j] * r[k - 1 - j]
        out[k] = acc
    return out


#: The linear (equation-error) form of the pilot (``pilot_models.fit.scan_delays``): u_c is
#: sum_i c_i x_i with the regressors x_i = signal SIGNAL[i] delayed by the ticks of
#: SHIFT[i] (0: none, 1: n_ephi, 2: n_ey, 3: n_ey + n_ephi). The signals are f_t''', f_t'',
#: phi, e_y'', e_y', e_y (rows of the base-signal array).
SCAN_SIGNAL = np.array([0, 1, 2, 3, 4, 4, 5])
SCAN_SHIFT = np.array([0, 1, 1, 2, 2, 3, 3])


@njit
def scan_gram(sig: np.ndarray, y: np.ndarray, w: np.ndarray, k0: int, n_ey: int,
              n_ephi: int, gram: np.ndarray, rhs: np.ndarray) -> float:
    """Adds one run's normal equations of the linear form at delays (n_ey, n_ephi) into
    ``gram`` (7 x 7) and ``rhs`` (7); returns the run's sum w y^2 over rows k0..n-1.
    ``sig`` (6, n): the base signals, already filtered like y (H_nms and the noise model);
    ``w`` (n): each row's weight (0: left out, as the fit leaves out ticks at the stop)."""
    n = y.shape[0]
    sh = np.empty(4, dtype=np.int64)
    sh[0] = 0
    sh[1] = n_ephi
    sh[2] = n_ey
    sh[3] = n_ey + n_ephi
    m = SCAN_SIGNAL.shape[0]
    # the 36 sums in one pass over the rows: each is a chain of dependent additions that
    # waits on itself, side by side they overlap (each sum's terms and their order are
    # those of a pass per sum: the same floats, a test holds them equal)
    x = np.empty(m)
    g = np.zeros((m, m))
    h = np.zeros(m)
    yy = 0.0
    for k in range(k0, n):
        wk = w[k]
        yk = y[k]
        yy += wk * yk * yk
        for i in range(m):
            x[i] = sig[SCAN_SIGNAL[i], k - sh[SCAN_SHIFT[i]]]
        for i in range(m):
            wx = wk * x[i]
            h[i] += wx * yk
            for j in range(i, m):
                g[i, j] += wx * x[j]
    for i in range(m):
        rhs[i] += h[i]
        for j in range(i, m):
            gram[i, j] += g[i, j]
            if j != i:
                gram[j, i] += g[i, j]
    return yy


@njit
def arma_filter(num: np.ndarray, den: np.ndarray, r: np.ndarray) -> np.ndarray:
    """e = num(q^-1) / den(q^-1) r with den[0] = 1, zero before sample 0 (what
    ``scipy.signal.lfilter(num, den, r)`` gives, a test holds them together; importing
    scipy.signal alone costs half a second of a fit's start-up)."""
    n = r.shape[0]
    out = np.empty(n)
    for k in range(n):
        acc = 0.0
        for j in range(min(num.shape[0], k + 1)):
            acc += num[j] * r[k - j]
        for j in range(1, min(den.shape[0], k + 1)):
            acc -= den[j] * out[k - j]
        out[k] = acc
    return out


@njit
def arma_filter_rows(num: np.ndarray, den: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``arma_filter`` along each row of a 2-D array. One row's recursion is a chain of
    dependent operations that waits on itself; the rows' chains are independent, so the
    rows are stepped together, and the two shapes a fit filters with (H_nms: 3 and 3
    coefficients; the remnant's whitener: 4 and 3) have their terms written out: 5 times
    faster on a Jacobian's columns. Each row's arithmetic is ``arma_filter``'s, in its
    order: the same floats (a test holds them equal)."""
    m, n = x.shape
    out = np.empty((m, n))
    nn = num.shape[0]
    nd = den.shape[0]
    fast = nd == 3 and (nn == 3 or nn == 4)
    head = min(max(nn, nd) - 1, n) if fast else n
    for k in range(head):  # the first samples, with fewer terms (and any other shape)
        jn = min(nn, k + 1)
        jd = min(nd, k + 1)
        for i in range(m):
            acc = 0.0
            for j in range(jn):
                acc += num[j] * x[i, k - j]
            for j in range(1, jd):
                acc -= den[j] * out[i, k - j]
            out[i, k] = acc
    if head == n:
        return out
    b0, b1, b2 = num[0], num[1], num[2]
    a1, a2 = den[1], den[2]
    if nn == 3:
        for k in range(head, n):
            for i in range(m):
                acc = 0.0
                acc += b0 * x[i, k]
                acc += b1 * x[i, k - 1]
                acc += b2 * x[i, k - 2]
                acc -= a1 * out[i, k - 1]
                acc -= a2 * out[i, k - 2]
                out[i, k] = acc
    else:
        b3 = num[3]
        for k in range(head, n):
            for i in range(m):
                acc = 0.0
                acc += b0 * x[i, k]
                acc += b1 * x[i, k - 1]
                acc += b2 * x[i, k - 2]
                acc += b3 * x[i, k - 3]
                acc -= a1 * out[i, k - 1]
                acc -= a2 * out[i, k - 2]
                out[i, k] = acc
    return out


@njit
def pilot_sensitivities(e, e1, e2, f2, f3, phi, n_ey, n_ephi, kty, ktphi, key, tey, kephi,
                        kcy_inv, kcphi_inv):
    """The pilot's u_c (before H_nms) fed the measured signals, and its derivatives by the
    five gains, as rows [u_c, K_t_y, K_t_phi, K_e_phi, K_e_y, T_e_y_s]: u_c is bilinear in
    them, so each is a sum of delayed signals (``fit.Problem._analytic_jacobian``). The
    inputs are e_y and its first two derivatives, f_t's second and third, and phi; kty and
    ktphi are K_t_y / K_c_y^-1 and K_t_phi / K_c_phi^-1. One pass, in the order of
    operations of the array expressions it replaced (the same floats), without their ten
    temporaries."""
    n = e.shape[0]
    ny = max(n_ey, 0)
    nf = max(n_ephi, 0)
    nb = max(n_ey + n_ephi, 0)
    out = np.empty((6, n))
    for k in range(n):
        j = k - ny
        i = k - nb
        d_phitd = key * (tey * e2[j] + e1[j]) if j >= 0 else 0.0
        phitd = kty * f3[k] + d_phitd
        if k >= nf:
            m = k - nf
            h = m - ny
            d_phit = key * (tey * e1[h] + e[h]) if h >= 0 else 0.0
            ephi_d = (kty * f2[m] + d_phit) - phi[m]
            f2_d = f2[m]
        else:
            ephi_d = 0.0
            f2_d = 0.0
        out[0, k] = ktphi * phitd + kephi * ephi_d
        out[1, k] = (ktphi * f3[k] + kephi * f2_d) / kcy_inv
        out[2, k] = phitd / kcphi_inv
        out[3, k] = ephi_d
        d1 = tey * e2[j] + e1[j] if j >= 0 else 0.0
        d2 = tey * e1[i] + e[i] if i >= 0 else 0.0
        out[4, k] = ktphi * d1 + kephi * d2
        g1 = e2[j] if j >= 0 else 0.0
        g2 = e1[i] if i >= 0 else 0.0
        out[5, k] = key * (ktphi * g1 + kephi * g2)
    return out


def remnant_whitener(omega_n: float, zeta_n: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of the monic whitening filter of Eq. 20's remnant filter sampled as the
    model pilot samples it (white noise held over a tick): H_n(q) = q^-1 B(q^-1) / A(q^-1);
    the prediction error of n is A(q^-1) / B_mp(q^-1) n, where B_mp is B with its zeros
    outside the unit circle reflected inside (the same spectrum) and scaled monic."""
    from plant.lti import remnant_filter

    a, b, c = remnant_filter(1.0, omega_n, zeta_n)
    ad, bd = zoh(a, b, dt)
    # transfer function C (zI - A)^-1 B: numerator from the Markov parameters
    den = np.poly(ad)  # z^3 + a1 z^2 + a2 z + a3
    h1 = float((c @ bd)[0, 0])
    h2 = float((c @ ad @ bd)[0, 0])
    h3 = float((c @ ad @ ad @ bd)[0, 0])
    # numerator b1 z^2 + b2 z + b3 with h_k the impulse response: b = conv(den, h) head
    b1 = h1
    b2 = h2 + den[1] * h1
    b3 = h3 + den[1] * h2 + den[2] * h1
    zeros = np.roots([b1, b2, b3]) if b1 != 0.0 else np.roots([b2, b3])
    zeros = np.where(np.abs(zeros) > 1.0, 1.0 / np.conj(zeros), zeros)
    num_mp = np.real(np.poly(zeros))
    return np.ascontiguousarray(den.real), np.ascontiguousarray(num_mp)
