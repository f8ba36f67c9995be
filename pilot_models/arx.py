"""Two-input ARX identification of the pilot (Eq. 18) and its Variance Accounted For (Eq. 22).

    A(q) u(t) = B_ft(q) f_t(t - nk_ft) + B_ey(q) e_y(t - nk_ey) + eps(t)
    A = 1 + a_1 q^-1 + ... + a_na q^-na,   B = b_0 + b_1 q^-1 + ... + b_(nb-1) q^-(nb-1)

Least squares over the rows t in [start, N): the lags reach back before ``start`` (into a
run's run-in), so every model fitted on one run uses exactly the same rows and the numbers of
different orders and delays are comparable. The regressor is built with stride tricks (one
strided copy per input, column-major for LAPACK), and the fit is a Householder QR of
``[Phi | u]``: theta = R^-1 Q^T u, RSS = R[p, p]^2, cov = sigma^2 R^-1 R^-T.

Repeated fits (order and delay searches) use one QR of the *largest* regressor: for any subset
S of its columns, ``||Phi_S theta - u||^2 = ||R[:, S] theta - R[:, -1]||^2`` exactly, so each
further fit is a least-squares problem of about a hundred rows instead of thousands, with the
numerical quality of a QR (no normal equations, whose squared condition number the smooth,
strongly collinear lags of f_t would not survive at n_b = 8).

VAF is always computed from the model *simulated* from f_t and e_y (u_hat = B_ft/A f_t +
B_ey/A e_y from zero initial conditions at the first sample of the record), never from the
one-step-ahead prediction, which is close to 100 % for any model of smooth data (SPEC §9).

Delay rule (used when no delays are given): ``choose_delays`` fits every pair (nk_ft, nk_ey)
in 0..nk_max (default 40 ticks = 0.4 s, above the model pilot's total 0.35 s) and keeps the
stable models. (1) The common delay nk_ft = nk_ey with the highest simulated VAF is the
default choice. (2) The best separate pair replaces it only if it cuts the unexplained
variance 100 - VAF by at least 10 % (PAIR_GAIN). f_t is so smooth that the VAF is nearly
flat along nk_ft; with remnant, a free pair then picks an arbitrary nk_ft (up to 100 deg of
phase error at 6 rad/s in our simulations), while in noise-free data of RFF a separate pair
is clearly better (8.9 instead of 62 deg). Ties go to the smaller delays (nk_ft + nk_ey, then
nk_ft). If no pair gives a stable model, the highest VAF of all is taken and the model is
reported unstable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from plant.jit import njit

#: Default upper end of the delay search (ticks); see the module docstring.
NK_MAX = 40
#: A separate (nk_ft, nk_ey) pair must cut the unexplained variance by this fraction to
#: replace the best common delay (module docstring).
PAIR_GAIN = 0.10


def _pair(x: int | tuple[int, int] | list[int], name: str) -> tuple[int, int]:
    if isinstance(x, (tuple, list)):
        if len(x) != 2:
            raise ValueError(f"{name}: expected one value or two (f_t, e_y), got {x!r}")
        return int(x[0]), int(x[1])
    return int(x), int(x)


def lag_block(x: np.ndarray, start: int, lo: int, hi: int) -> np.ndarray:
    """Columns x(t - lo), x(t - lo - 1), ..., x(t - hi) for rows t = start..N-1 (a strided
    view, no copy)."""
    n = x.shape[0]
    if hi < lo:
        return np.empty((n - start, 0))
    if start - hi < 0:
        raise ValueError(f"lag {hi} reaches before the first sample (start {start})")
    w = sliding_window_view(x[start - hi : n - lo], hi - lo + 1)
    return w[:, ::-1]


def design(
    u: np.ndarray,
    f_t: np.ndarray,
    e_y: np.ndarray,
    na: int,
    lags_ft: tuple[int, int],
    lags_ey: tuple[int, int],
    start: int,
    *,
    with_output: bool = True,
) -> np.ndarray:
    """``[Phi | u]`` in column-major order (what LAPACK wants, so no hidden transpose copy):
    columns -u(t-1)..-u(t-na), f_t(t-lo)..f_t(t-hi), e_y(t-lo)..e_y(t-hi), then u(t).
    Each block is one strided copy of ``lag_block``."""
    blocks = [
        (u, 1, na, -1.0),
        (f_t, lags_ft[0], lags_ft[1], 1.0),
        (e_y, lags_ey[0], lags_ey[1], 1.0),
    ]
    n = u.shape[0] - start
    p = sum(max(hi - lo + 1, 0) for _, lo, hi, _ in blocks)
    m = np.empty((n, p + int(with_output)), order="F")
    c = 0
    for x, lo, hi, sign in blocks:
        k = hi - lo + 1
        if k <= 0:
            continue
        if sign < 0:
            np.negative(lag_block(x, start, lo, hi), out=m[:, c : c + k])
        else:
            m[:, c : c + k] = lag_block(x, start, lo, hi)
        c += k
    if with_output:
        m[:, p] = u[start:]
    return m


def regressor(
    u: np.ndarray,
    f_t: np.ndarray,
    e_y: np.ndarray,
    na: int,
    nb_ft: int,
    nb_ey: int,
    nk_ft: int,
    nk_ey: int,
    start: int,
) -> np.ndarray:
    """Phi with columns [-u(t-1)..-u(t-na), f_t(t-nk_ft)..., e_y(t-nk_ey)...], rows t >= start."""
    return design(
        u, f_t, e_y, na, (nk_ft, nk_ft + nb_ft - 1), (nk_ey, nk_ey + nb_ey - 1), start,
        with_output=False,
    )


def qr_r(m: np.ndarray) -> np.ndarray:
    """The triangular factor R of a tall column-major matrix (Householder QR, LAPACK dgeqrf,
    overwriting ``m``); numpy's qr would first copy and transpose it."""
    from scipy.linalg import lapack

    k = m.shape[1]
    qr, _tau, _work, info = lapack.dgeqrf(m, overwrite_a=True)
    if info != 0:  # pragma: no cover - LAPACK argument error
        raise np.linalg.LinAlgError(f"dgeqrf info {info}")
    return np.triu(qr[:k, :k])


def max_lag(na: int, nb_ft: int, nb_ey: int, nk_ft: int, nk_ey: int) -> int:
    return max(na, nk_ft + nb_ft - 1, nk_ey + nb_ey - 1, 0)


@njit
def _simulate_kernel(
    a: np.ndarray, b_ft: np.ndarray, b_ey: np.ndarray, nk_ft: int, nk_ey: int,
    f_t: np.ndarray, e_y: np.ndarray,
) -> np.ndarray:
    """A(q) u_hat = B_ft(q) f_t(t - nk_ft) + B_ey(q) e_y(t - nk_ey), zero initial state."""
    n = f_t.shape[0]
    out = np.zeros(n)
    na = a.shape[0] - 1
    nbf = b_ft.shape[0]
    nbe = b_ey.shape[0]
    for t in range(n):
        acc = 0.0
        for j in range(min(nbf, t - nk_ft + 1)):
            acc += b_ft[j] * f_t[t - nk_ft - j]
        for j in range(min(nbe, t - nk_ey + 1)):
            acc += b_ey[j] * e_y[t - nk_ey - j]
        for j in range(1, min(na, t) + 1):
            acc -= a[j] * out[t - j]
        out[t] = acc
    return out


@njit
def schur_stable(a: np.ndarray) -> bool:
    """All roots of the monic A(z) = z^n + a_1 z^(n-1) + ... + a_n inside the unit circle
    (Schur-Cohn step-down: every reflection coefficient |k| < 1). Same answer as
    ``np.roots`` (a test holds them together), a hundred times cheaper in a search."""
    p = a.copy()
    n = p.shape[0] - 1
    while n > 0:
        k = p[n] / p[0]
        if not (abs(k) < 1.0):
            return False
        q = np.empty(n)
        for i in range(n):
            q[i] = (p[i] - k * p[n - i]) / (1.0 - k * k)
        p = q
        n -= 1
    return True


def simulate(
    a: np.ndarray, b_ft: np.ndarray, b_ey: np.ndarray, nk_ft: int, nk_ey: int,
    f_t: np.ndarray, e_y: np.ndarray,
) -> np.ndarray:
    """The model's output from its inputs alone: u_hat = q^-nk_ft B_ft/A f_t + q^-nk_ey B_ey/A
    e_y, zero initial conditions at sample 0 (a compiled loop; ``simulate_lfilter`` is its
    scipy twin). An unstable model overflows to inf/nan, which ``vaf`` turns into -inf."""
    f = lambda x: np.ascontiguousarray(x, dtype=np.float64)  # noqa: E731
    return _simulate_kernel(f(a), f(b_ft), f(b_ey), int(nk_ft), int(nk_ey), f(f_t), f(e_y))


def simulate_lfilter(
    a: np.ndarray, b_ft: np.ndarray, b_ey: np.ndarray, nk_ft: int, nk_ey: int,
    f_t: np.ndarray, e_y: np.ndarray,
) -> np.ndarray:
    """``simulate`` with scipy.signal.lfilter: each input through q^-nk B/A."""
    from scipy.signal import lfilter

    bf = np.concatenate([np.zeros(nk_ft), b_ft])
    be = np.concatenate([np.zeros(nk_ey), b_ey])
    with np.errstate(over="ignore", invalid="ignore"):
        return lfilter(bf, a, f_t) + lfilter(be, a, e_y)


def vaf(u: np.ndarray, u_hat: np.ndarray) -> float:
    """Eq. 22 in percent: (1 - sum|u - u_hat|^2 / sum u^2) * 100; -inf if u_hat blew up."""
    with np.errstate(over="ignore", invalid="ignore"):
        num = float(np.sum((u - u_hat) ** 2))
    den = float(np.sum(u * u))
    if not np.isfinite(num):
        return float("-inf")
    if den == 0.0:
        return float("nan")
    return (1.0 - num / den) * 100.0


@dataclass(frozen=True)
class ArxModel:
    """One fitted two-input ARX model with its uncertainty and fit quality."""

    na: int
    nb_ft: int
    nb_ey: int
    nk_ft: int
    nk_ey: int
    a: np.ndarray  # [1, a_1, ..., a_na]
    b_ft: np.ndarray  # [b_0, ..., b_(nb_ft-1)]
    b_ey: np.ndarray
    cov: np.ndarray  # covariance of theta = [a_1.., b_ft.., b_ey..]: sigma^2 (Phi^T Phi)^-1
    sigma2: float  # residual variance RSS / (N - p)
    rss: float
    n_samples: int
    vaf: float = float("nan")  # Eq. 22 over the fit's rows, from the simulated output
    dt: float = 0.01
    extra: dict = field(default_factory=dict)

    @property
    def theta(self) -> np.ndarray:
        return np.concatenate([self.a[1:], self.b_ft, self.b_ey])

    @property
    def stderr(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    @property
    def n_params(self) -> int:
        return self.na + self.nb_ft + self.nb_ey

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.a) if self.na else np.empty(0, complex)

    @property
    def stable(self) -> bool:
        """All roots of A(z) strictly inside the unit circle."""
        p = self.poles
        return bool(np.all(np.isfinite(p)) and np.all(np.abs(p) < 1.0))

    @property
    def bic(self) -> float:
        """Schwarz criterion N ln(RSS/N) + p ln N (smaller is better)."""
        n = self.n_samples
        return float(n * np.log(max(self.rss, 1e-300) / n) + self.n_params * np.log(n))

    def simulate(self, f_t: np.ndarray, e_y: np.ndarray) -> np.ndarray:
        return simulate(self.a, self.b_ft, self.b_ey, self.nk_ft, self.nk_ey, f_t, e_y)

    def to_dict(self) -> dict:
        return {
            "na": self.na,
            "nb": self.nb_ft if self.nb_ft == self.nb_ey else [self.nb_ft, self.nb_ey],
            "nk_ft": self.nk_ft,
            "nk_ey": self.nk_ey,
            "a": self.a.tolist(),
            "b_ft": self.b_ft.tolist(),
            "b_ey": self.b_ey.tolist(),
            "stderr": self.stderr.tolist(),
            "vaf": self.vaf,
            "stable": self.stable,
            "n_samples": self.n_samples,
            "sigma2": self.sigma2,
            "bic": self.bic,
        }


def _solve_triangular(t: np.ndarray, with_cov: bool = True):
    """theta, RSS and (Phi^T Phi)^-1 from the triangular factor ``t`` of ``[Phi | u]``
    ((p+1) x (p+1)): theta = R^-1 (Q^T u), RSS = t[p, p]^2, (Phi^T Phi)^-1 = R^-1 R^-T."""
    from scipy.linalg import solve_triangular

    p = t.shape[1] - 1
    if p == 0:
        return np.empty(0), float(t[0, 0] ** 2), np.empty((0, 0))
    r = t[:p, :p]
    d = np.abs(np.diag(r))
    col = np.linalg.norm(r, axis=0)
    if np.any(d <= 1e-14 * np.maximum(col, 1e-300)):  # rank deficient: minimum-norm answer
        theta = np.linalg.lstsq(r, t[:p, p], rcond=None)[0]
        res = r @ theta - t[:p, p]
        rinv = np.linalg.pinv(r)
        return theta, float(res @ res + t[p, p] ** 2), rinv @ rinv.T
    theta = solve_triangular(r, t[:p, p], check_finite=False)
    if not with_cov:
        return theta, float(t[p, p] ** 2), np.full((p, p), np.nan)
    rinv = solve_triangular(r, np.eye(p), check_finite=False)
    return theta, float(t[p, p] ** 2), rinv @ rinv.T


class Record:
    """One run's signals and the first row of the fit (the measurement window's start).

    ``rows`` (optional, one bool per row start..N-1) keeps only some rows in the fit and the
    VAF: a run joined from intact stretches around a gap (``sessions.intact``) leaves out
    the rows whose lags reach across a seam and the run-in after it."""

    def __init__(
        self, u: np.ndarray, f_t: np.ndarray, e_y: np.ndarray, start: int, dt: float = 0.01,
        rows: np.ndarray | None = None,
    ) -> None:
        self.u = np.ascontiguousarray(u, dtype=np.float64)
        self.f_t = np.ascontiguousarray(f_t, dtype=np.float64)
        self.e_y = np.ascontiguousarray(e_y, dtype=np.float64)
        if not (self.u.shape == self.f_t.shape == self.e_y.shape) or self.u.ndim != 1:
            raise ValueError("u, f_t and e_y must be 1-D arrays of equal length")
        self.start = int(start)
        self.dt = dt
        self.rows = None
        if rows is not None and not np.all(rows):
            self.rows = np.asarray(rows, dtype=bool)
            if self.rows.shape != (max(self.u.shape[0] - self.start, 0),):
                raise ValueError("rows must hold one flag per row start..N-1")
        self.n = self.u.shape[0] - self.start if self.rows is None else int(self.rows.sum())

    def keep(self, m: np.ndarray) -> np.ndarray:
        """The rows of a design matrix (or a column) that the fit uses."""
        return m if self.rows is None else np.asfortranarray(m[self.rows])

    def vaf_of(
        self, a: np.ndarray, b_ft: np.ndarray, b_ey: np.ndarray, nk_ft: int, nk_ey: int
    ) -> float:
        """Eq. 22 over rows start..N-1 (those kept) of the model simulated from sample 0."""
        u_hat = simulate(a, b_ft, b_ey, nk_ft, nk_ey, self.f_t, self.e_y)
        return vaf(self.keep(self.u[self.start :]), self.keep(u_hat[self.start :]))

    def make_model(
        self, na: int, nb_ft: int, nb_ey: int, nk_ft: int, nk_ey: int,
        theta: np.ndarray, rss: float, inv_gram: np.ndarray, with_vaf: bool = True,
    ) -> ArxModel:
        sigma2 = rss / max(self.n - theta.size, 1)
        a = np.concatenate([[1.0], theta[:na]])
        b_ft = theta[na : na + nb_ft].copy()
        b_ey = theta[na + nb_ft :].copy()
        v = self.vaf_of(a, b_ft, b_ey, nk_ft, nk_ey) if with_vaf else float("nan")
        return ArxModel(
            na=na, nb_ft=nb_ft, nb_ey=nb_ey, nk_ft=nk_ft, nk_ey=nk_ey,
            a=a, b_ft=b_ft, b_ey=b_ey, cov=sigma2 * inv_gram, sigma2=sigma2, rss=rss,
            n_samples=self.n, vaf=v, dt=self.dt,
        )


class ArxData(Record):
    """One run's signals prepared for many fits: the R factor of the largest regressor.

    ``na_max`` and the lag ranges of f_t and e_y (``lags_ft = (lo, hi)``) bound every model
    that ``fit`` can then give without touching the samples again: for a subset S of the
    columns, ``||Phi_S theta - u|| = ||R[:, S] theta - R[:, -1]||``, a problem of about a
    hundred rows solved by one more (small) QR.
    """

    def __init__(
        self,
        u: np.ndarray,
        f_t: np.ndarray,
        e_y: np.ndarray,
        *,
        start: int | None = None,
        na_max: int = 8,
        lags_ft: tuple[int, int] = (0, NK_MAX + 7),
        lags_ey: tuple[int, int] = (0, NK_MAX + 7),
        dt: float = 0.01,
        rows: np.ndarray | None = None,
    ) -> None:
        lag = max(na_max, lags_ft[1], lags_ey[1])
        super().__init__(u, f_t, e_y, lag if start is None else start, dt, rows)
        if self.start < lag:
            raise ValueError(f"start {self.start} is before the largest lag {lag}")
        self.na_max = na_max
        self.lags_ft = (int(lags_ft[0]), int(lags_ft[1]))
        self.lags_ey = (int(lags_ey[0]), int(lags_ey[1]))
        m = self.keep(design(self.u, self.f_t, self.e_y, na_max, self.lags_ft, self.lags_ey,
                             self.start))
        if self.n <= m.shape[1]:
            raise ValueError(f"{self.n} samples are too few for {m.shape[1] - 1} parameters")
        self.r = qr_r(m)
        self._off_ft = na_max
        self._off_ey = na_max + self.lags_ft[1] - self.lags_ft[0] + 1

    def columns(self, na: int, nb_ft: int, nb_ey: int, nk_ft: int, nk_ey: int) -> np.ndarray:
        """Indices of this model's columns (and the output's, last) within the stored R."""
        if not 0 <= na <= self.na_max:
            raise ValueError(f"na {na} outside 0..{self.na_max}")
        for nk, nb, (lo, hi), nm in (
            (nk_ft, nb_ft, self.lags_ft, "f_t"),
            (nk_ey, nb_ey, self.lags_ey, "e_y"),
        ):
            if nb and (nk < lo or nk + nb - 1 > hi):
                raise ValueError(f"{nm} lags {nk}..{nk + nb - 1} outside {lo}..{hi}")
        c_ft = self._off_ft + nk_ft - self.lags_ft[0] + np.arange(nb_ft)
        c_ey = self._off_ey + nk_ey - self.lags_ey[0] + np.arange(nb_ey)
        out = np.concatenate([np.arange(na), c_ft, c_ey, [self.r.shape[1] - 1]])
        return out.astype(np.intp)

    def fit(
        self,
        na: int,
        nb: int | tuple[int, int],
        nk: int | tuple[int, int],
        *,
        with_vaf: bool = True,
        with_cov: bool = True,
    ) -> ArxModel:
        """The least-squares model of these orders and delays, from the stored R (searches
        skip the VAF or the covariance when they do not need them)."""
        nb_ft, nb_ey = _pair(nb, "nb")
        nk_ft, nk_ey = _pair(nk, "nk")
        sub = self.r[:, self.columns(na, nb_ft, nb_ey, nk_ft, nk_ey)]
        theta, rss, inv_gram = _solve_triangular(qr_r(np.asfortranarray(sub)), with_cov)
        return self.make_model(na, nb_ft, nb_ey, nk_ft, nk_ey, theta, rss, inv_gram, with_vaf)


    def fit_orders(
        self, na_values: list[int], nb: int, nk: tuple[int, int]
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
        """(a, b_ft, b_ey, RSS) for every n_a in ``na_values`` at one n_b: the columns are
        ordered [B_ft, B_ey, A, u] so each n_a is a leading block of one QR, and only a
        triangular solve per n_a remains (the order search's inner loop)."""
        from scipy.linalg import solve_triangular

        nk_ft, nk_ey = nk
        full = self.columns(self.na_max, nb, nb, nk_ft, nk_ey)
        na_cols, rest = full[: self.na_max], full[self.na_max :]
        order = np.concatenate([rest[:-1], na_cols, rest[-1:]])
        t = qr_r(np.asfortranarray(self.r[:, order]))
        y = t[:, -1]
        out = []
        for na in na_values:
            k = 2 * nb + na
            th = solve_triangular(t[:k, :k], y[:k], check_finite=False)
            rss = float(y[k:] @ y[k:])
            a = np.concatenate([[1.0], th[2 * nb :]])
            out.append((a, th[:nb].copy(), th[nb : 2 * nb].copy(), rss))
        return out


def fit_arx(
    u: np.ndarray,
    f_t: np.ndarray,
    e_y: np.ndarray,
    na: int,
    nb: int | tuple[int, int],
    nk: int | tuple[int, int],
    *,
    start: int | None = None,
    dt: float = 0.01,
    with_vaf: bool = True,
    rows: np.ndarray | None = None,
) -> ArxModel:
    """One ARX fit straight from the samples: QR of this model's own ``[Phi | u]``.

    ``nb`` and ``nk`` are one value for both inputs or a pair (f_t, e_y). ``start`` is the
    first row of the fit (default: the largest lag, i.e. every sample that has all its lags);
    for a run, the measurement window's first tick.
    """
    nb_ft, nb_ey = _pair(nb, "nb")
    nk_ft, nk_ey = _pair(nk, "nk")
    if min(na, nb_ft, nb_ey, nk_ft, nk_ey) < 0:
        raise ValueError("orders and delays must be >= 0")
    lag = max_lag(na, nb_ft, nb_ey, nk_ft, nk_ey)
    rec = Record(u, f_t, e_y, lag if start is None else start, dt, rows)
    if rec.start < lag:
        raise ValueError(f"start {rec.start} is before the largest lag {lag}")
    m = rec.keep(design(
        rec.u, rec.f_t, rec.e_y, na, (nk_ft, nk_ft + nb_ft - 1), (nk_ey, nk_ey + nb_ey - 1),
        rec.start,
    ))
    if rec.n <= m.shape[1]:
        raise ValueError(f"{rec.n} samples are too few for {m.shape[1] - 1} parameters")
    theta, rss, inv_gram = _solve_triangular(qr_r(m))
    return rec.make_model(na, nb_ft, nb_ey, nk_ft, nk_ey, theta, rss, inv_gram, with_vaf)


def fit_lstsq_loop(
    u: np.ndarray, f_t: np.ndarray, e_y: np.ndarray, na: int, nb: int, nk: tuple[int, int],
    start: int,
) -> np.ndarray:
    """The plain way, for the benchmark: a regressor built row by row in Python and
    ``numpy.linalg.lstsq``. Returns theta."""
    nk_ft, nk_ey = nk
    rows = []
    for t in range(start, u.shape[0]):
        row = [-u[t - j] for j in range(1, na + 1)]
        row += [f_t[t - nk_ft - j] for j in range(nb)]
        row += [e_y[t - nk_ey - j] for j in range(nb)]
        rows.append(row)
    return np.linalg.lstsq(np.array(rows), u[start:], rcond=None)[0]


@dataclass(frozen=True)
class DelaySearch:
    """Result of the delay rule: the chosen model and the VAF of every pair searched."""

    model: ArxModel
    nk_ft: np.ndarray  # the searched values (axis 0 of vaf)
    nk_ey: np.ndarray  # (axis 1)
    vaf: np.ndarray  # simulated VAF (%) per pair, -inf where the output blew up
    stable: np.ndarray  # per pair


def choose_delays(
    data: ArxData,
    na: int,
    nb: int | tuple[int, int],
    nk_ft: range | list[int] | None = None,
    nk_ey: range | list[int] | None = None,
    *,
    gain: float = PAIR_GAIN,
    rank_unstable: bool = True,
    search: str = "grid",
) -> DelaySearch:
    """The delay rule (module docstring): a common delay by max simulated VAF among stable
    models, replaced by the best separate pair only if that cuts 100 - VAF by ``gain``.
    ``rank_unstable=False`` skips ranking the pairs when none is stable (searches that drop
    unstable orders anyway); the smallest delays are then returned, unstable.
    ``search="axes"``: the pairs fitted are the common delays and the two axes through the
    best of them (stable, else by VAF), not the whole grid (121 fits instead of 1681 at
    nk_max 40; the rule as it is over those pairs; ``vaf`` -inf and ``stable`` False where
    not fitted)."""
    if search not in ("grid", "axes"):
        raise ValueError(f"search {search!r}: grid or axes")
    nb_ft, nb_ey = _pair(nb, "nb")
    ks_ft = np.asarray(list(range(NK_MAX + 1) if nk_ft is None else nk_ft), dtype=int)
    ks_ey = np.asarray(list(range(NK_MAX + 1) if nk_ey is None else nk_ey), dtype=int)
    v = np.full((ks_ft.size, ks_ey.size), -np.inf)
    st = np.zeros((ks_ft.size, ks_ey.size), dtype=bool)
    seen = np.zeros((ks_ft.size, ks_ey.size), dtype=bool)
    diag = ks_ft[:, None] == ks_ey[None, :]

    def visit(cells) -> None:
        for i, j in cells:
            if seen[i, j]:
                continue
            seen[i, j] = True
            kf, ke = int(ks_ft[i]), int(ks_ey[j])
            m = data.fit(na, (nb_ft, nb_ey), (kf, ke), with_vaf=False, with_cov=False)
            st[i, j] = schur_stable(m.a)
            if st[i, j]:
                x = data.vaf_of(m.a, m.b_ft, m.b_ey, m.nk_ft, m.nk_ey)
                v[i, j] = x if np.isfinite(x) else -np.inf

    def rank_unstable_cells() -> None:  # no stable pair: rank by VAF anyway (all poor)
        for i, j in np.argwhere(seen):
            kf, ke = int(ks_ft[i]), int(ks_ey[j])
            m = data.fit(na, (nb_ft, nb_ey), (kf, ke), with_cov=False)
            v[i, j] = m.vaf if np.isfinite(m.vaf) else -np.inf

    def best_of(mask: np.ndarray) -> tuple[int, int] | None:
        score = np.where(mask, v, -np.inf)
        if not mask.any():
            return None
        top = np.max(score)
        cand = np.argwhere((score == top) & mask)
        kf_c, ke_c = ks_ft[cand[:, 0]], ks_ey[cand[:, 1]]
        i, j = cand[np.lexsort((kf_c, kf_c + ke_c))[0]]
        return int(i), int(j)

    if search == "grid" or not diag.any():
        visit(np.argwhere(np.ones_like(st)))
    else:
        visit(np.argwhere(diag))
        if not st.any():
            rank_unstable_cells()
        centre = best_of(diag & (st if st.any() else seen))
        if centre is not None:
            ci, cj = centre
            visit([(ci, j) for j in range(ks_ey.size)] + [(i, cj) for i in range(ks_ft.size)])
            v[~st & seen] = -np.inf  # the unstable ones ranked afresh below if need be
    if not st.any() and rank_unstable:
        rank_unstable_cells()
    pool = st if st.any() else seen
    common = best_of(pool & diag)
    pair = best_of(pool)
    choice = pair
    if common is not None and pair is not None:
        miss_c, miss_p = 100.0 - v[common], 100.0 - v[pair]
        if not (np.isfinite(miss_c) and miss_p < (1.0 - gain) * miss_c):
            choice = common
            if not np.isfinite(miss_c):
                choice = pair
    i, j = choice
    model = fit_arx(  # refit from the samples: the search's big R is less exact
        data.u, data.f_t, data.e_y, na, (nb_ft, nb_ey), (int(ks_ft[i]), int(ks_ey[j])),
        start=data.start, dt=data.dt, rows=data.rows,
    )
    return DelaySearch(model=model, nk_ft=ks_ft, nk_ey=ks_ey, vaf=v, stable=st)


__all__ = [
    "ArxData",
    "ArxModel",
    "DelaySearch",
    "NK_MAX",
    "Record",
    "choose_delays",
    "fit_arx",
    "fit_lstsq_loop",
    "lag_block",
    "regressor",
    "schur_stable",
    "simulate",
    "simulate_lfilter",
    "vaf",
]
