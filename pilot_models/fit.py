"""Fitting the paper's pilot model itself (SPEC §6: Figs. 3-5, Eqs. 3-9) to recorded runs.

ARX (``pilot_models.arx``) gives a curve; the paper's question, whether a pilot uses roll and
lateral feedforward and how much, is answered by the model's own parameters K_t_y and
K_t_phi ("we would like to identify H_ty and H_tphi directly"). ``fit`` estimates

    K_e_phi, tau_e_phi_s, K_e_y, T_e_y_s, tau_e_y_s, omega_nms, zeta_nms, K_t_y, K_t_phi

(the names of the config's ``pilot`` section and its sets) from u and what the pilot saw,
over the measurement window, one run or several pooled into one parameter set.

The model is the model pilot's own kernel (``pilot_read_impl``): delays are whole ticks, as
the model pilot flies them, searched on a grid while the other seven parameters are fitted
continuously by ``scipy.optimize.least_squares``; a fitted set can be flown and replayed as
it is.

Methods (``METHODS``). The remnant moves e_y and phi through the loop, so it is correlated
with the pilot's later inputs:

* ``open``: output error of the pilot fed the *measured* e_y, phi (and f_t's derivatives),
  residual taken as white. Biased: the residual is the remnant, coloured (Eq. 20's filter
  rings for about 0.3 s), and the delayed measured inputs carry its past.
* ``closed``: output error of the whole loop simulated from the external signals (f_t and
  f_dphi, which the remnant cannot touch): the plant is known exactly. Consistent, but the
  residual is the remnant passed through the closed loop, about 3.5 times the remnant's
  energy, and only f_t and the 11 sines excite the model: the estimates scatter widely.
* ``pem`` (default): prediction error of the pilot fed the measured inputs, with an AR noise
  model of the remnant fitted jointly (Eq. 20's filter with its omega_n and zeta_n free,
  ``NOISE``): the residual, u - u_hat through the model's whitening filter,
  is the remnant's innovation, white and independent of everything the pilot saw before it
  (the direct method of closed-loop identification, consistent because the noise model
  can represent the remnant and the loop has a delay). The remnant's own excitation of the
  loop then informs the fit: its spread over seeds is several times smaller than closed's.

``compare_methods`` measures the three on model data (bias and spread over seeds).

Start and delays. For fixed H_nms and noise model, the pilot is linear in seven products of
its gains (``fit_kernels.SCAN_SIGNAL``), so the delay grid is first scanned by linear least
squares of the whitened equation (``scan_delays``: every pair of a coarse grid, then the
neighbourhood of the best), which also gives a start for the gains. The nonlinear fit then
starts from that and from the config's own values and walks the delay grid to the best
pair of whole ticks (a pattern search over the eight neighbours, each pair's continuous
parameters refitted from the best so far), then profiles the criterion through it
(``delay_profile``) and moves to a lower pair on the profile if there is one.

The stop. Where the recorded stick sits at its stop, the plant clamped u: all that is
known there is that the wanted u went past it. Those ticks are left out of the criterion
and of the delay scan; for ``pem`` also the ticks after each that the whitening filter
carries the left-out residual into (``settle_ticks``: it is the remnant's size, ~250 times
the innovation's). Fitted through them, RFF seed 5 (0.29 % of its window at the stop)
ended at omega_nms = 100 (the bound) with K_t_phi 1.99; without them, 11.2 and 0.74.
Any contact is reported (``stop_warning``).

Uncertainty. The residual is not white for ``open`` and ``closed`` (and ``pem``'s only
approximately), so standard errors are a HAC (Newey-West, Bartlett kernel) sandwich,
(J'J)^-1 (sum of the scores' autocovariances) (J'J)^-1, with the bandwidth of Andrews'
AR(1) plug-in rule, per run and summed over the runs of a pooled fit. The delays are
chosen on the grid, not known: their share is the likelihood-weighted spread of the
estimates along the criterion's profile over the delay grid through the chosen pair
(``delay_profile``: all of tau_e_y's grid, tau_e_phi near the chosen), added to the
sandwich's variances; the delays' own standard errors are that profile's spread. With
only the pairs the pattern search visited, the errors were 2-6 times smaller than the
spread of the estimates over seeds. For a pilot without lateral feedforward (FB, RFF)
the criterion is nearly flat along tau_e_y and K_t_phi trades against it: the lateral
error reaches u through K_e_y (T_e_y s + 1) (K_t_phi s + K_e_phi e^(-s tau_e_phi))
e^(-s tau_e_y), whose first-order term T_e_y + K_t_phi / K_e_phi - tau_e_phi - tau_e_y
does not tell them apart; only f_t''' (through K_t_y) excites K_t_phi on its own.
The result's ``ridge`` (``delay_ridge``) reports that valley per delay: the pairs within
RIDGE_LOGLIK log-likelihood units of the best, each parameter's range over them, its
correlation with the delay and the share of its variance the delay's choice makes; where
that share is most of a feedforward gain's variance, a warning says the data do not
separate the two (FB seeds 0-4 pooled: K_t_phi 0.003..0.292 over tau_e_phi 0.25..0.29 s,
64 % of its variance). The estimator itself is the likelihood's: the remnant enters at
the stick through Eq. 20's filter, which pem's noise model represents exactly, so a
reweighting of frequencies can only lose efficiency; what the data do not hold, no
weighting recovers.

VAF (Eq. 22) is that of the fitted model *simulated* from the measured inputs, as for ARX:
u_hat of the pilot fed the measured e_y, phi, f_t (no noise model); ``vaf_closed_loop`` is
that of the whole loop simulated from f_t and f_dphi alone.
"""

from __future__ import annotations

import contextlib
import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pilot_models import fit_kernels as fk
from pilot_models.blas import one_blas_thread
from pilot_models.config import PilotConfig
from pilot_models.fit_names import DEFAULT_METHOD, METHODS, NAMES
from pilot_models.model_pilot import _GAIN, pack_pilot
from plant import channels as ch
from plant.errors import UsageError
from plant.helicopter import _KCY, _SGAIN, _SMAX, disturbance_table, pack_plant

#: The noise model of ``pem``: Eq. 20's remnant filter with its omega_n, zeta_n fitted
#: (start: the config's), within these bounds. Its whitening keeps the low frequencies
#: (H_n is flat there), so the feedforward's low-frequency evidence counts; a free AR
#: model can put a root at z = 1 and difference it away (it did: FB fitted as K_t_y = 1).
NOISE = ("omega_n", "zeta_n")
NOISE_BOUNDS = {"omega_n": (3.0, 60.0), "zeta_n": (0.05, 2.0)}
#: The continuous parameters in the order of the fit vector, and their bounds. The
#: feedforward gains may come out negative (a fit reports what it finds).
CONTINUOUS = ("K_e_phi", "K_e_y", "T_e_y_s", "omega_nms", "zeta_nms", "K_t_y", "K_t_phi")
BOUNDS = {
    # K_e_phi >= 0.25 (a tenth of Table 1's): the pilot closes the roll loop (the paper's
    # serial model). Near K_e_phi = 0 the model has a second family of fits (no roll
    # feedback, tau_e_phi at the grid's end, K_t_y 1.2-2.3) that a few LFF runs with
    # remnant reach, one of them with a lower criterion than the truth's
    "K_e_phi": (0.25, 50.0), "K_e_y": (0.0, 10.0), "T_e_y_s": (0.0, 20.0),
    "omega_nms": (1.0, 100.0), "zeta_nms": (0.01, 5.0),
    "K_t_y": (-10.0, 10.0), "K_t_phi": (-10.0, 10.0),
}
#: Delay grid: tau_e_y_s in [0, 0.4] s, tau_e_phi_s in [0, 0.6] s (whole ticks).
DELAY_MAX_S = {"tau_e_y_s": 0.4, "tau_e_phi_s": 0.6}
#: (ftol, xtol) of the delay search's fits. The criterion is mostly the remnant's own
#: energy: two delay pairs differ by 1e-4 of it or less, so a looser ftol ranks pairs by
#: how far their fits got, not by how well they fit.
LOOSE_TOL = (1e-9, 1e-6)
#: The delay search's pattern search stops after this many moves (12 made FB runs a third
#: slower, to the same pooled estimates).
MAX_MOVES = 8
_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))
#: The profile's pairs: every tick within PROFILE_DENSE of the best, every PROFILE_STRIDE-th
#: beyond (each pair's likelihood weighted by the ticks it stands for), and at most
#: PROFILE_NFEV evaluations a pair (warm from its neighbour, they need few).
PROFILE_DENSE = 2
#: 3, not 2: 15 % less CPU a fit; over seeds 0-9 of the four models 37 of 40 runs and all
#: 8 pools gave the same estimates (3 runs moved one tick), every spread/stderr ratio
#: within 0.14 of stride 2's (scripts/fit_targets.py)
PROFILE_STRIDE = 3
PROFILE_NFEV = 4
#: The delays' share of the standard errors comes from the profile of the criterion over
#: the delay grid through the chosen pair: every n_ey of the grid at the chosen n_ephi, and
#: n_ephi within this many ticks of the chosen at the chosen n_ey (``delay_profile``). The
#: tau_e_y valley is long and flat for a pilot without feedforward (FB: the criterion
#: within 3.6 log-likelihood units over 0-0.4 s, K_t_phi moving 0.1-0.9 along it), so
#: the pairs the pattern search happened to visit gave too small a share.
PROFILE_EPHI = 6
#: The start's feedforward gains (``FitRun.from_frames``).
START_FEEDFORWARD = 0.5
#: ``settle_ticks``: the whitening filter's impulse response, relative to its peak, below
#: which a residual left out at the stop no longer reaches the kept ticks.
SETTLE_LEVEL = 1e-6
#: The Jacobian of ``open`` and ``pem`` from the pilot's structure
#: (``Problem._analytic_jacobian``) instead of a simulation per column.
ANALYTIC_JACOBIAN = True
#: A window shorter than this is refused.
MIN_WINDOW_S = 10.0
#: A run whose stick sits at its stop for more than this share of the window is refused.
MAX_AT_STOP = 0.05


class FitError(UsageError):
    """A run that cannot be fitted (too short, stick at its stop, ...): one line."""


# ----------------------------------------------------------------------------- data


@dataclass
class FitRun:
    """What a fit needs of one run: its frames, its window and the packed plant and pilot
    of its configuration (the plant simulates the closed loop; the pilot vector gives the
    stick gain and the config's values are a start)."""

    name: str
    frames: np.ndarray  # (n, N_CHANNELS), the recorded run
    start: int  # first tick of the measurement window
    plant: np.ndarray  # pack_plant of the run's config
    pilot: np.ndarray  # pack_pilot of the run's config, remnant off
    dt: float
    K_c_y_inverse: float
    K_c_phi_inverse: float
    defaults: dict[str, float]  # the start: the config's values (NAMES and NOISE)
    _table: np.ndarray | None = field(default=None, repr=False)

    @classmethod
    def from_frames(cls, frames: np.ndarray, cfg: PilotConfig, name: str = "run",
                    start: int | None = None) -> FitRun:
        """A run's frames (``plant.channels`` columns) and its config. The start is the
        config's feedback, neuromuscular and remnant values with K_t_y = K_t_phi =
        START_FEEDFORWARD (half way between Table 1's sets: the recorded pilot.model says
        nothing about a subject)."""
        pc = cfg.pilot
        dt = cfg.timing.dt
        k0 = int(round(cfg.timing.measurement_start_s * cfg.timing.rate_hz)) \
            if start is None else int(start)
        defaults = {
            "K_e_phi": pc.K_e_phi, "tau_e_phi_s": pc.tau_e_phi_s, "K_e_y": pc.K_e_y,
            "T_e_y_s": pc.T_e_y_s, "tau_e_y_s": pc.tau_e_y_s, "omega_nms": pc.omega_nms,
            "zeta_nms": pc.zeta_nms, "K_t_y": START_FEEDFORWARD,
            "K_t_phi": START_FEEDFORWARD, "omega_n": cfg.remnant.omega_n,
            "zeta_n": cfg.remnant.zeta_n,
        }
        return cls(
            name=name, frames=np.ascontiguousarray(frames, dtype=np.float64),
            start=min(k0, len(frames)), plant=pack_plant(cfg),
            pilot=pack_pilot(cfg, pc.model, remnant=False), dt=dt,
            K_c_y_inverse=pc.K_c_y_inverse, K_c_phi_inverse=pc.K_c_phi_inverse,
            defaults={k: float(v) for k, v in defaults.items()},
        )

    @property
    def n(self) -> int:
        return self.frames.shape[0]

    @property
    def u(self) -> np.ndarray:
        return self.frames[:, ch.U]

    @property
    def table(self) -> np.ndarray:
        """The disturbance terms of every tick (the closed loop's external input)."""
        if self._table is None:
            self._table = disturbance_table(self.plant, self.n)
        return self._table

    def ticks(self, tau_s: float) -> int:
        return fk.ticks_of(tau_s, self.dt)

    def candidate(self, values: dict[str, float], n_ey: int, n_ephi: int) -> np.ndarray:
        return fk.candidate(self.pilot, values, n_ey, n_ephi, self.dt,
                            self.K_c_y_inverse, self.K_c_phi_inverse)


def check_run(run: FitRun) -> None:
    """Refuse, in one line, what cannot be fitted: a window shorter than MIN_WINDOW_S,
    samples that are not finite, u zero throughout, the stick at its stop for more than
    MAX_AT_STOP of the window."""
    win = run.n - run.start
    if win * run.dt < MIN_WINDOW_S - 1e-9:
        raise FitError(f"{run.name}: the measurement window holds {win * run.dt:.2f} s, "
                       f"too short to fit the pilot model (at least {MIN_WINDOW_S:g} s)")
    cols = [ch.U, ch.STICK, ch.E_Y, ch.PHI, ch.F_T_DOT, ch.F_T_DDOT, ch.F_T_DDDOT,
            ch.Y_DOT, ch.Y_DDOT]
    if not np.all(np.isfinite(run.frames[:, cols])):
        raise FitError(f"{run.name}: the run has samples that are not finite (a damaged or "
                       "torn file); it cannot be fitted")
    u = run.u[run.start:]
    if not np.any(u != 0.0):
        raise FitError(f"{run.name}: u is zero throughout the window: nothing to fit")
    at_stop = stop_share(run)
    if at_stop > MAX_AT_STOP:
        raise FitError(f"{run.name}: the stick is at its stop for {100 * at_stop:.0f} % of "
                       f"the window (more than {100 * MAX_AT_STOP:.0f} %): a linear pilot "
                       "model cannot be fitted to it")


def stop_share(run: FitRun) -> float:
    """The share of the window's ticks at which the stick sits at its stop (the plant
    clamps it there: u no longer follows the linear model)."""
    return float(np.mean(stop_ticks(run)[run.start:]))


def stop_ticks(run: FitRun) -> np.ndarray:
    """The ticks of the whole record at which the recorded stick sits at its stop."""
    smax = float(run.plant[_SMAX])
    return np.abs(run.frames[:, ch.STICK]) >= smax * (1 - 1e-9)


def settle_ticks(run: FitRun) -> int:
    """How long pem's whitening filter (at the run's start values of the noise model)
    carries a residual on: the ticks until its impulse response is below SETTLE_LEVEL of
    its peak. A residual left out at the stop is the remnant's size, some 250 times the
    whitened residual's: what the filter carries of it must be that much smaller before
    the ticks after it count again."""
    num, den = fk.remnant_whitener(run.defaults["omega_n"], run.defaults["zeta_n"], run.dt)
    n = int(round(5.0 / run.dt))
    h = np.abs(fk.arma_filter(num, den, np.r_[1.0, np.zeros(n - 1)]))
    below = np.flatnonzero(h >= SETTLE_LEVEL * h.max())
    return int(below[-1]) if below.size else 0


def _dilate(mask: np.ndarray, after: int) -> np.ndarray:
    """``mask`` with the ``after`` ticks following each True set too."""
    if after <= 0:
        return mask.copy()
    idx = np.flatnonzero(mask)
    out = mask.copy()
    for k in idx:
        out[k: k + after + 1] = True
    return out


def stop_warning(name: str, share: float, ticks: int, left_out: int) -> str:
    """The warning of a run whose stick touches its stop (any contact: before those ticks
    were left out, one RFF run at 0.29 % of its window fitted omega_nms = 100 and K_t_phi
    1.99, twice the spread over ten seeds)."""
    return (f"{name}: the stick touches its stop for {100 * share:.2f} % of the window "
            f"({ticks} ticks): the plant clamps u there, so the fit leaves out those ticks "
            f"and what the noise model carries of them ({left_out} ticks in all); a pilot "
            "at the stop is not the linear model")


def check_fixed(fixed: dict[str, float], dt: float | None = None) -> dict[str, float]:
    """``--fix`` values: known names, finite numbers, delays whole ticks, within bounds."""
    out = {}
    for k, v in fixed.items():
        if k not in NAMES:
            raise UsageError(f"--fix {k}: not a parameter of the pilot model "
                             f"({', '.join(NAMES)})")
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise UsageError(f"--fix {k}={v}: not a number") from None
        if not math.isfinite(x):
            raise UsageError(f"--fix {k}={v}: not a finite number")
        if k in fk.DELAYS:
            if not 0.0 <= x <= 2.0:
                raise UsageError(f"--fix {k}={v}: a delay within 0..2 s")
            if dt is not None and abs(x / dt - round(x / dt)) > 1e-6:
                raise UsageError(f"--fix {k}={v}: not a whole number of ticks of {dt:g} s")
        else:
            lo, hi = BOUNDS[k]
            if not lo <= x <= hi:
                raise UsageError(f"--fix {k}={v}: must be within {lo:g}..{hi:g}")
        out[k] = x
    return out


# ----------------------------------------------------------------------------- problem


def _closed_key(run: FitRun) -> tuple[bytes, int]:
    return run.plant.tobytes(), run.n


class Problem:
    """The residual of a set of runs as a function of the free parameters, for one method;
    ``backend`` "compiled" (the kernels) or "python" (their plain twins, for the bench).

    The fit vector is the free continuous parameters (``CONTINUOUS`` less the fixed ones),
    then, for ``pem``, the noise model's omega_n and zeta_n."""

    def __init__(self, runs: Sequence[FitRun], method: str, fixed: dict[str, float],
                 backend: str = "compiled", noise: dict[str, float] | None = None) -> None:
        if method not in METHODS:
            raise UsageError(f"--method {method}: one of {', '.join(METHODS)}")
        self.runs = list(runs)
        self.method = method
        self.fixed = dict(fixed)
        self.free = [k for k in CONTINUOUS if k not in self.fixed]
        # pem's noise model: fitted, or held at ``noise`` (the delay search holds it at the
        # config's: fitted from a poor start, it absorbs the feedforward's low-frequency
        # mismatch, e.g. omega_n 7 rad/s with K_t_y stuck at the start)
        self.noise = NOISE if method == "pem" and noise is None else ()
        self.noise_held = np.array([noise[k] for k in NOISE]) \
            if method == "pem" and noise is not None else None
        self.backend = backend
        self.lb = np.array([BOUNDS[k][0] for k in self.free]
                           + [NOISE_BOUNDS[k][0] for k in self.noise])
        self.ub = np.array([BOUNDS[k][1] for k in self.free]
                           + [NOISE_BOUNDS[k][1] for k in self.noise])
        self.u = [r.u for r in self.runs]
        # the ticks the recorded stick sits at its stop: their residuals (and, whitened,
        # what the filter carries of them, ``settle_ticks``) are left out of the criterion
        self._clamped: list[np.ndarray | None] = []
        self._keep: list[np.ndarray | None] = []
        for r in self.runs:
            c = stop_ticks(r)
            if not c.any():
                self._clamped.append(None)
                self._keep.append(None)
                continue
            settle = settle_ticks(r) if method == "pem" else 0
            self._clamped.append(c)
            self._keep.append(~_dilate(c, settle)[r.start:])
        self.sizes = [r.n - r.start if k is None else int(k.sum())
                      for r, k in zip(self.runs, self._keep)]
        self._sig: list[tuple[np.ndarray, ...] | None] = [None] * len(self.runs)
        self.n_eval = 0
        self._filters: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}
        self._groups: dict[tuple[bytes, int], list[int]] = {}
        for i, r in enumerate(self.runs):
            self._groups.setdefault(_closed_key(r), []).append(i)
        if backend == "python":
            from plant.task import _target_vec, disturbance_at

            self._targets = {}
            for key, idx in self._groups.items():
                r = self.runs[idx[0]]
                t = np.arange(r.n + 1) * r.dt
                self._targets[key] = (_target_vec.py_func(t, r.plant[5:]).T.copy(),
                                      disturbance_at.py_func(0.0, r.plant, 5))

    @property
    def n_free(self) -> int:
        return len(self.free)

    def values(self, x: np.ndarray) -> dict[str, float]:
        v = dict(self.fixed)
        v.update(zip(self.free, (float(a) for a in x[: self.n_free])))
        return v

    def simulate(self, x: np.ndarray, n_ey: int, n_ephi: int) -> list[np.ndarray]:
        """u_hat of every run (whole record): the pilot on the measured frames (open, pem)
        or the simulated loop (closed)."""
        self.n_eval += 1
        v = self.values(x)
        out: list[np.ndarray | None] = [None] * len(self.runs)
        if self.method == "closed":
            for key, idx in self._groups.items():
                r = self.runs[idx[0]]
                q = r.candidate(v, n_ey, n_ephi)
                if self.backend == "python":
                    tg, f0 = self._targets[key]
                    uh = fk.closed_loop_u_py(r.plant, q, tg, r.table, f0, r.n)
                else:
                    uh = fk.closed_loop_u(r.plant, q, r.table, r.n)
                for i in idx:
                    out[i] = uh
        else:
            for i, r in enumerate(self.runs):
                q = r.candidate(v, n_ey, n_ephi)
                if self.backend == "python":
                    out[i] = fk.open_loop_u_py(r.frames, q, r.plant)
                else:
                    out[i] = fk.open_loop_u(r.frames, q, r.plant)
        return out  # type: ignore[return-value]

    def _whiten(self, xn: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The prediction error of the noise model with parameters ``xn`` (none: r)."""
        if not len(xn):
            return r
        key = (float(xn[0]), float(xn[1]))
        f = self._filters.get(key)
        if f is None:
            f = fk.remnant_whitener(key[0], key[1], self.runs[0].dt)
            if len(self._filters) > 64:
                self._filters.clear()
            self._filters[key] = f
        if self.backend == "python":
            from scipy.signal import lfilter

            return lfilter(f[0], f[1], r, axis=-1)
        if r.ndim == 2:
            return fk.arma_filter_rows(f[0], f[1], np.ascontiguousarray(r))
        return fk.arma_filter(f[0], f[1], r)

    def raw(self, x: np.ndarray, n_ey: int, n_ephi: int) -> list[np.ndarray]:
        """u - u_hat of every run, whole record, before the noise model."""
        return [u - uh for u, uh in zip(self.u, self.simulate(x, n_ey, n_ephi))]

    def _xn(self, x: np.ndarray) -> np.ndarray:
        return self.noise_held if self.noise_held is not None else np.asarray(x[self.n_free:])

    def _post(self, i: int, xn: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Run i's part of the residual vector from its raw residual ``e`` (whole record;
        or one such row per column of a Jacobian): zero at the ticks its stick is at the
        stop, whitened, the window's kept ticks."""
        c = self._clamped[i]
        if c is not None:
            e = np.where(c, 0.0, e)
        w = self._whiten(xn, e)[..., self.runs[i].start:]
        k = self._keep[i]
        return w if k is None else w[..., k]

    def residuals(self, x: np.ndarray, n_ey: int, n_ephi: int) -> np.ndarray:
        xn = self._xn(x)
        return np.concatenate([self._post(i, xn, e)
                               for i, e in enumerate(self.raw(x, n_ey, n_ephi))])

    def _signals(self, i: int) -> tuple[np.ndarray, ...]:
        """Run i's e_y, e_y', e_y'', f_t'', f_t''', phi as the pilot reads them."""
        if self._sig[i] is None:
            fr = self.runs[i].frames
            self._sig[i] = (fr[:, ch.E_Y], fr[:, ch.F_T_DOT] - fr[:, ch.Y_DOT],
                            fr[:, ch.F_T_DDOT] - fr[:, ch.Y_DDOT], fr[:, ch.F_T_DDOT],
                            fr[:, ch.F_T_DDDOT], fr[:, ch.PHI])
        return self._sig[i]

    def _analytic_jacobian(self, x: np.ndarray, n_ey: int, n_ephi: int) -> np.ndarray:
        """The Jacobian of the pilot fed the measured signals (``open``, ``pem``) from its
        structure: u_c is bilinear in the five gains, so its derivatives are sums of the
        delayed signals, each filtered by H_nms (one pass of the filter over all the
        columns); omega_nms and zeta_nms by forward differences of H_nms alone; zero where
        the stick of the candidate is clamped. A test holds it to the forward differences
        of whole simulations, which cost a simulation a column."""
        xn = self._xn(x)
        v = self.values(x)
        dt = self.runs[0].dt
        b, a = _nms_tf(v["omega_nms"], v["zeta_nms"], dt)
        gains = [k for k in self.free if k not in ("omega_nms", "zeta_nms")]
        nms = [(j, k) for j, k in enumerate(self.free) if k in ("omega_nms", "zeta_nms")]
        jac = np.empty((sum(self.sizes), x.size))
        o = 0
        for i, r in enumerate(self.runs):
            e, e1, e2, f2, f3, phi = self._signals(i)
            kty = v["K_t_y"] / r.K_c_y_inverse
            ktphi = v["K_t_phi"] / r.K_c_phi_inverse
            sens = fk.pilot_sensitivities(e, e1, e2, f2, f3, phi, n_ey, n_ephi, kty, ktphi,
                                          v["K_e_y"], v["T_e_y_s"], v["K_e_phi"],
                                          r.K_c_y_inverse, r.K_c_phi_inverse)
            uc = sens[0]
            rows = fk.arma_filter_rows(b, a, sens[[0] + [_SENS_ROW[k] for k in gains]])
            gain = float(r.pilot[_GAIN])
            smax = float(r.plant[_SMAX])
            # d(u - u_hat) / d(x0): zero where the candidate's stick is clamped
            scale = np.where(np.abs(rows[0] / gain) < smax, -float(r.plant[_SGAIN]) / gain,
                             0.0)
            cols = {k: rows[1 + g] for g, k in enumerate(gains)}
            for j, k in nms:
                h = 1e-7 * max(abs(x[j]), 0.1)
                xp = x[j] + h if x[j] + h <= self.ub[j] else x[j] - h
                om, ze = (xp, v["zeta_nms"]) if k == "omega_nms" else (v["omega_nms"], xp)
                bp, ap = _nms_tf(om, ze, dt)
                cols[k] = (fk.arma_filter(bp, ap, uc) - rows[0]) / (xp - x[j])
            m = self.sizes[i]
            # every column through the noise model in one pass of the filter
            block = self._post(i, xn, scale * np.array([cols[k] for k in self.free]))
            jac[o:o + m, :self.n_free] = block.T
            o += m
        if x.size > self.n_free:  # the noise model's columns: refiltering the residual
            base = self.raw(x, n_ey, n_ephi)
            for j in range(self.n_free, x.size):
                h = 1e-7 * max(abs(x[j]), 0.1)
                xp = x.copy()
                xp[j] = x[j] + h if x[j] + h <= self.ub[j] else x[j] - h
                xnp = np.asarray(xp[self.n_free:])
                jac[:, j] = np.concatenate([(self._post(i, xnp, e0) - self._post(i, xn, e0))
                                            / (xp[j] - x[j]) for i, e0 in enumerate(base)])
        return jac

    def jacobian(self, x: np.ndarray, n_ey: int, n_ephi: int) -> np.ndarray:
        """The Jacobian of the residual: from the pilot's structure for ``open`` and
        ``pem`` with the compiled backend (``_analytic_jacobian``), else by forward
        differences (``forward_jacobian``)."""
        if self.method != "closed" and self.backend == "compiled" and ANALYTIC_JACOBIAN:
            return self._analytic_jacobian(x, n_ey, n_ephi)
        return self.forward_jacobian(x, n_ey, n_ephi)

    def forward_jacobian(self, x: np.ndarray, n_ey: int, n_ephi: int) -> np.ndarray:
        """Forward differences: one simulation per model parameter; the noise model's
        columns only refilter the residual."""
        xn = self._xn(x)
        base = self.raw(x, n_ey, n_ephi)
        m = sum(self.sizes)
        jac = np.empty((m, x.size))
        for j in range(x.size):
            h = 1e-7 * max(abs(x[j]), 0.1)
            xp = x.copy()
            xp[j] = x[j] + h if x[j] + h <= self.ub[j] else x[j] - h
            step = xp[j] - x[j]
            col = []
            if j < self.n_free:
                sims = self.simulate(xp, n_ey, n_ephi)
                for i, (e0, uh, u) in enumerate(zip(base, sims, self.u)):
                    col.append(self._post(i, xn, (u - uh - e0) / step))
            else:
                xnp = np.asarray(xp[self.n_free:])
                for i, e0 in enumerate(base):
                    col.append((self._post(i, xnp, e0) - self._post(i, xn, e0)) / step)
            jac[:, j] = np.concatenate(col)
        return jac

    def start_vector(self, values: dict[str, float]) -> np.ndarray:
        x = [float(np.clip(values[k], *BOUNDS[k])) for k in self.free]
        x += [float(np.clip(values[k], *NOISE_BOUNDS[k])) for k in self.noise]
        return np.array(x)


#: The rows of ``fit_kernels.pilot_sensitivities`` by gain (row 0 is u_c itself).
_SENS_ROW = {"K_t_y": 1, "K_t_phi": 2, "K_e_phi": 3, "K_e_y": 4, "T_e_y_s": 5}


@dataclass
class _Point:
    n_ey: int
    n_ephi: int
    x: np.ndarray
    cost: float
    status: int
    nfev: int
    message: str
    jac: np.ndarray | None = None
    #: least_squares' active_mask: -1 / +1 where a bound is active (trf's iterates stay
    #: strictly inside, so a value "at" its bound is only near it: zeta_nms 4.995 of 5)
    active: np.ndarray | None = None


def _solve(prob: Problem, x0: np.ndarray, n_ey: int, n_ephi: int, *,
           plain: bool = False, loose: bool = False, max_nfev: int | None = None) -> _Point:
    """least_squares at one delay pair; ``loose``: the delay search's cheaper tolerance."""
    from scipy.optimize import least_squares

    x0 = np.clip(x0, prob.lb, prob.ub)
    if plain:  # scipy's own forward differences (the bench's plain alternative)
        jac: Callable | str = "2-point"
    else:
        def jac(x):
            return prob.jacobian(x, n_ey, n_ephi)
    with np.errstate(all="ignore"):
        try:
            r = least_squares(lambda x: prob.residuals(x, n_ey, n_ephi), x0, jac=jac,
                              bounds=(prob.lb, prob.ub), x_scale="jac",
                              ftol=LOOSE_TOL[0] if loose else 1e-10,
                              xtol=LOOSE_TOL[1] if loose else 1e-8,
                              max_nfev=max_nfev or (30 if loose else 200))
        except ValueError as exc:  # residuals not finite at the start
            return _Point(n_ey, n_ephi, x0, math.inf, -1, 0, str(exc))
    cost = float(2.0 * r.cost) if np.isfinite(r.cost) else math.inf
    return _Point(n_ey, n_ephi, r.x, cost, int(r.status), int(r.nfev), str(r.message), r.jac,
                  np.asarray(r.active_mask))


# ----------------------------------------------------------------------------- start


def _nms_tf(omega: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """H_nms's exact ZOH step as a transfer function (b, a) in q^-1."""
    ad, bd = fk.nms_matrices(omega, zeta, dt)
    a = np.array([1.0, -(ad[0, 0] + ad[1, 1]), ad[0, 0] * ad[1, 1] - ad[0, 1] * ad[1, 0]])
    b = np.array([0.0, bd[0, 0], ad[0, 1] * bd[1, 0] - ad[1, 1] * bd[0, 0]])
    return b, a


def _base_signals(fr: np.ndarray) -> np.ndarray:
    return np.array([
        fr[:, ch.F_T_DDDOT], fr[:, ch.F_T_DDOT], fr[:, ch.PHI],
        fr[:, ch.F_T_DDOT] - fr[:, ch.Y_DDOT], fr[:, ch.F_T_DOT] - fr[:, ch.Y_DOT],
        fr[:, ch.E_Y],
    ])


def _from_products(c: np.ndarray, kcy_inv: float, kcphi_inv: float) -> dict | None:
    """The gains from the seven products of the linear form (None if they make no
    sense: K_e_phi or K_e_y not positive)."""
    k_ephi = -c[2]
    if not (k_ephi > 1e-6 and c[6] > 1e-9):
        return None
    k_ey = c[6] / k_ephi
    return {"K_e_phi": k_ephi, "K_t_y": kcy_inv * c[1] / k_ephi, "K_e_y": k_ey,
            "T_e_y_s": c[5] / c[6], "K_t_phi": kcphi_inv * c[4] / k_ey}


@dataclass
class ScanResult:
    """The delay scan: residual sum of squares of the linear form per pair (NaN where not
    computed, inf where its normal equations are singular), and the best pair of each of
    the best distinct regions with the gains it implies (None: no sensible gains)."""

    n_ey: np.ndarray
    n_ephi: np.ndarray
    rss: np.ndarray
    candidates: list[tuple[tuple[int, int], dict[str, float] | None]]

    @property
    def best(self) -> tuple[int, int]:
        return self.candidates[0][0]

    def _profile(self) -> np.ndarray:
        full = np.where(np.isnan(self.rss), np.inf, self.rss)
        return full.min(axis=0)

    def ephi_candidates(self, regions: int = 2, separation: int = 4) -> list[int]:
        """The n_ephi of the best ``regions`` minima of the profile min over n_ey."""
        prof = self._profile()
        out: list[int] = []
        for j in np.argsort(prof):
            if not np.isfinite(prof[j]) or len(out) == regions:
                break
            if all(abs(int(self.n_ephi[j]) - o) >= separation for o in out):
                out.append(int(self.n_ephi[j]))
        return out or [int(self.n_ephi[0])]

    def best_ey(self, n_ephi: int) -> int:
        """The scan's best n_ey at this n_ephi."""
        j = int(np.argmin(np.abs(self.n_ephi - n_ephi)))
        col = np.where(np.isnan(self.rss[:, j]), np.inf, self.rss[:, j])
        return int(self.n_ey[int(np.argmin(col))])


def scan_delays(runs: Sequence[FitRun], values: dict[str, float], ey_range: Sequence[int],
                ephi_range: Sequence[int], coarse: int = 3, regions: int = 3,
                separation: int = 4, run: Callable | None = None) -> ScanResult:
    """The delay pairs ranked by the linear least squares of the pilot's equation-error
    form (module docstring), with H_nms at ``values`` (omega_nms, zeta_nms) and the
    residual whitened by the noise model at ``values`` (omega_n, zeta_n): every
    ``coarse``-th pair first, then every pair near the best ``regions`` pairs that lie
    ``separation`` ticks or more apart; those regions' best pairs are the candidates.
    ``run(fn, jobs)`` maps each pass's two halves (``_Shared.run``: here, or one in the
    fit's twin)."""
    r0 = runs[0]
    ey = np.asarray(list(ey_range), dtype=int)
    ep = np.asarray(list(ephi_range), dtype=int)
    rss = np.full((ey.size, ep.size), np.nan)
    coefs: dict[tuple[int, int], np.ndarray] = {}
    if run is None:
        run = functools.partial(_Shared(runs).run, None)
    key = _scan_key(values)

    def compute(cells: list[tuple[int, int]]) -> None:
        cells = [c for c in dict.fromkeys(cells) if np.isnan(rss[c])]
        pairs = [(int(ey[i]), int(ep[j])) for i, j in cells]
        halves = [h for h in (pairs[0::2], pairs[1::2]) if h]
        got = run(_job_scan, [(key, h) for h in halves])
        by_pair = {p: v for h, vals in zip(halves, got) for p, v in zip(h, vals)}
        for cell, pair in zip(cells, pairs):
            rss[cell], coefs[cell] = by_pair[pair]

    def regions_of(table: np.ndarray) -> list[tuple[int, int]]:
        full = np.where(np.isnan(table), np.inf, table)
        out: list[tuple[int, int]] = []
        for o in np.argsort(full, axis=None):
            if not np.isfinite(full.flat[o]) or len(out) == regions:
                break
            i, j = np.unravel_index(int(o), full.shape)
            if all(max(abs(int(ey[i]) - int(ey[a_])), abs(int(ep[j]) - int(ep[b_])))
                   >= separation for a_, b_ in out):
                out.append((int(i), int(j)))
        return out

    compute([(i, j) for i in range(0, ey.size, coarse) for j in range(0, ep.size, coarse)])
    compute([(i, j) for ci, cj in regions_of(rss)
             for i in range(max(0, ci - coarse), min(ey.size, ci + coarse + 1))
             for j in range(max(0, cj - coarse), min(ep.size, cj + coarse + 1))])
    cands = []
    for i, j in regions_of(rss):
        vals = _from_products(coefs[(i, j)], r0.K_c_y_inverse, r0.K_c_phi_inverse)
        cands.append(((int(ey[i]), int(ep[j])), vals))
    if not cands:
        cands = [((int(ey[0]), int(ep[0])), None)]
    return ScanResult(ey, ep, rss, cands)


def _scan_key(values: dict[str, float]) -> tuple[float, ...]:
    return tuple(float(values[k]) for k in ("omega_nms", "zeta_nms", "omega_n", "zeta_n"))


class _Shared:
    """What a fit's independent jobs share: the runs and the scan's data once made
    (``prep``, per process: here, and in the twin, which was forked with the runs but
    makes its own); ``run`` maps jobs here or with the twin and adds up the evaluations
    they cost, wherever they ran."""

    def __init__(self, runs: Sequence[FitRun]) -> None:
        self.runs = list(runs)
        self._prep: dict[tuple[float, ...], list[tuple]] = {}
        self.evals = 0

    def run(self, twin, fn: Callable, args: list[tuple]) -> list:
        """``fn(self, *a)`` for each of ``args`` (with ``twin``: every other one there);
        each returns (value, evaluations of the search's problem, of the pre-fit's)."""
        out = twin.map(fn, args) if twin is not None else [fn(self, *a) for a in args]
        res = []
        for value, n_search, n_pre in out:
            self.evals += n_search + n_pre
            res.append(value)
        return res

    def prep(self, key: tuple[float, ...]) -> list[tuple]:
        """Each run's regressors filtered by H_nms and the noise model at ``key``
        (omega_nms, zeta_nms, omega_n, zeta_n), its whitened u, weights and start."""
        if key in self._prep:
            return self._prep[key]
        r0 = self.runs[0]
        b, a = _nms_tf(key[0], key[1], r0.dt)
        wn, wd = fk.remnant_whitener(key[2], key[3], r0.dt)
        prep = []
        for r in self.runs:
            sig = fk.arma_filter_rows(b, a, np.ascontiguousarray(_base_signals(r.frames)))
            sig = fk.arma_filter_rows(wn, wd, sig)
            # the ticks at the stop and what the whitening carries of them left out, as
            # the fit's criterion leaves them out (``Problem``)
            stop = stop_ticks(r)
            w = (~_dilate(stop, settle_ticks(r))).astype(np.float64)
            y = fk.arma_filter(wn, wd, np.ascontiguousarray(np.where(stop, 0.0, r.u)))
            prep.append((sig, y, w, r.start))
        self._prep = {key: prep}
        return prep


def _job_scan(data: _Shared, key: tuple[float, ...], pairs: list[tuple[int, int]]):
    """The scan's linear least squares at each delay pair: [(rss, the seven products)]
    (rss inf where the normal equations are singular). A job: no problem evaluations."""
    prep = data.prep(key)
    out = []
    for n_ey, n_ephi in pairs:
        g = np.zeros((7, 7))
        h = np.zeros(7)
        yy = 0.0
        for sig, y, w, k0 in prep:
            yy += fk.scan_gram(sig, y, w, max(k0, n_ey + n_ephi), n_ey, n_ephi, g, h)
        val = math.inf
        c = np.full(7, np.nan)
        scale = np.sqrt(np.diag(g))
        if np.all(scale > 0):
            gs = g / np.outer(scale, scale)
            if np.linalg.cond(gs) < 1e12:
                c = np.linalg.solve(gs, h / scale) / scale
                val = yy - float(h @ c)
        out.append((val, c))
    return out, 0, 0


# ----------------------------------------------------------------------------- result


@dataclass
class FitResult:
    """One fit (one run, or several pooled into one parameter set)."""

    runs: list[str]
    method: str
    params: dict[str, float]
    stderr: dict[str, float | None]
    fixed: list[str]
    vaf: float  # Eq. 22, the model simulated from the measured inputs
    vaf_closed_loop: float  # Eq. 22, the whole loop simulated from f_t and f_dphi
    converged: bool
    message: str
    cost: float
    n_samples: int
    delays_ticks: dict[str, int]
    at_bounds: list[str]
    hac_lags: int
    nfev: int
    evaluations: int
    seconds: float
    noise_model: dict[str, float] = field(default_factory=dict)
    cov: np.ndarray | None = field(default=None, repr=False)
    free: list[str] = field(default_factory=list)
    frequency: dict | None = None
    #: run name -> share of its window with the stick at its stop (runs that touch it)
    stop_contact: dict[str, float] = field(default_factory=dict)
    #: what a reader must know before trusting the numbers (stop contact, bounds, ...)
    warnings: list[str] = field(default_factory=list)
    #: the criterion's valley along each delay (``delay_ridge``)
    ridge: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = {
            "runs": self.runs, "method": self.method,
            "params": self.params if self.converged else None,
            "stderr": self.stderr if self.converged else None,
            "fixed": self.fixed, "vaf": self.vaf if self.converged else None,
            "vaf_closed_loop": self.vaf_closed_loop if self.converged else None,
            "converged": self.converged, "message": self.message,
            "n_samples": self.n_samples, "delays_ticks": self.delays_ticks,
            "at_bounds": self.at_bounds, "hac_lags": self.hac_lags, "nfev": self.nfev,
            "evaluations": self.evaluations, "seconds": self.seconds,
            "noise_model": self.noise_model, "stop_contact": self.stop_contact,
            "warnings": self.warnings, "ridge": self.ridge,
        }
        if not self.converged:  # the numbers of a failed fit, marked as such
            d["failed_estimate"] = {"params": self.params, "vaf": self.vaf}
        if self.frequency is not None:
            d["frequency"] = self.frequency
        return d


def _andrews_lags(scores: list[np.ndarray]) -> int:
    """Andrews' (1991) AR(1) plug-in bandwidth of the Bartlett kernel over the score
    columns of the runs (the HAC's number of lags)."""
    num = den = 0.0
    n = 0
    for g in scores:
        n += g.shape[0]
        for j in range(g.shape[1]):
            x = g[:, j] - g[:, j].mean()
            if x.size < 3 or not np.any(x):
                continue
            rho = float(np.dot(x[1:], x[:-1]) / np.dot(x[:-1], x[:-1]))
            rho = min(max(rho, -0.99), 0.99)
            s2 = float(np.mean((x[1:] - rho * x[:-1]) ** 2))
            num += 4.0 * rho**2 * s2**2 / ((1 - rho) ** 6 * (1 + rho) ** 2)
            den += s2**2 / (1 - rho) ** 4
    if den == 0.0:
        return 0
    alpha = num / den
    n_run = n / max(len(scores), 1)
    return int(min(max(math.ceil(1.1447 * (alpha * n_run) ** (1 / 3)), 1), n_run // 4))


def hac_covariance(jac: np.ndarray, resid: np.ndarray, sizes: Sequence[int],
                   lags: int | None = None) -> tuple[np.ndarray, int]:
    """The Newey-West sandwich (J'J)^-1 S (J'J)^-1 of a least-squares fit whose residual
    ``resid`` (rows: the runs' windows one after the other, ``sizes``) is autocorrelated;
    S sums, per run, the Bartlett-weighted autocovariances of the scores J_t e_t up to
    ``lags`` (default: Andrews' plug-in). Returns (covariance, lags)."""
    scores = []
    o = 0
    for m in sizes:
        scores.append(jac[o:o + m] * resid[o:o + m, None])
        o += m
    if lags is None:
        lags = _andrews_lags(scores)
    p = jac.shape[1]
    s = np.zeros((p, p))
    for g in scores:
        s += g.T @ g
        for lag in range(1, lags + 1):
            w = 1.0 - lag / (lags + 1.0)
            gam = g[lag:].T @ g[:-lag]
            s += w * (gam + gam.T)
    n = jac.shape[0]
    s *= n / max(n - p, 1)
    bread = np.linalg.pinv(jac.T @ jac)
    return bread @ s @ bread, lags


# ----------------------------------------------------------------------------- fit


def _delay_range(run: FitRun, key: str, fixed: dict[str, float]) -> list[int]:
    if key in fixed:
        return [run.ticks(fixed[key])]
    return list(range(0, run.ticks(DELAY_MAX_S[key]) + 1))


def fit(runs: FitRun | Sequence[FitRun], method: str = DEFAULT_METHOD,
        fixed: dict[str, float] | None = None, *, start: dict[str, float] | None = None,
        delays: tuple[int, int] | None = None, backend: str = "compiled",
        search: bool = True, plain: bool = False, parallel: bool = False) -> FitResult:
    """Fit the pilot model to one run or pool several into one parameter set.

    ``fixed``: parameters held at a value (``--fix``); ``start``: start values (default:
    the run's config, ``FitRun.defaults``) and ``delays`` (n_ey, n_ephi) the start pair
    (default: from ``scan_delays``, with the config's pair as a further start);
    ``search=False`` keeps the start pair. ``backend="python", plain=True`` is the same
    fit over the plain-Python simulations with scipy's own differences (``bench_fit``).
    ``parallel``: the independent solves shared with a forked twin of this process
    (``pilot_models.twin``; the same result, on two cores) - not where the caller already
    runs fits side by side."""
    # BLAS threads on these small, tall matrices only fight (25 ms an SVD instead of 1)
    with one_blas_thread():
        return _fit(runs, method, fixed, start, delays, backend, search, plain, parallel)


def _fit(runs, method, fixed, start, delays, backend, search, plain,
         parallel=False) -> FitResult:
    t0 = time.perf_counter()
    runs = [runs] if isinstance(runs, FitRun) else list(runs)
    if not runs:
        raise UsageError("no runs to fit")
    if len({r.dt for r in runs}) != 1:
        raise UsageError("runs of different tick rates cannot be pooled")
    for r in runs:
        check_run(r)
    fixed = check_fixed(fixed or {}, runs[0].dt)
    prob = Problem(runs, method, fixed, backend)
    r0 = runs[0]
    base = dict(r0.defaults)
    base.update(start or {})
    base.update(fixed)
    ey_rng = _delay_range(r0, "tau_e_y_s", fixed)
    ep_rng = _delay_range(r0, "tau_e_phi_s", fixed)
    lo_ey, hi_ey, lo_ep, hi_ep = ey_rng[0], ey_rng[-1], ep_rng[0], ep_rng[-1]

    def inside(ny: int, nphi: int) -> tuple[int, int]:
        return min(max(ny, lo_ey), hi_ey), min(max(nphi, lo_ep), hi_ep)

    cfg_pair = inside(r0.ticks(base["tau_e_y_s"]), r0.ticks(base["tau_e_phi_s"]))
    held = {k: base[k] for k in NOISE}
    search_prob = Problem(runs, method, fixed, backend, noise=held) if prob.noise else prob
    # pem's whitened criterion is nearly flat along the feedforward gains far from the
    # optimum (least_squares stops where it started, K_t 0.5): each start is first fitted
    # by plain output error (``open``), whose criterion weighs the low frequencies, and
    # then by the method's own criterion
    pre = Problem(runs, "open", fixed, backend) if method == "pem" else None
    cache: dict[tuple[int, int], _Point] = {}
    best: _Point | None = None
    jobs = _Jobs(search_prob, pre, plain)
    if delays is None:  # the scan's data made before the twin forks: it has them too, and
        jobs.prep(_scan_key(base))  # the compiled kernels' first load is not paid twice
    with _twin(jobs, parallel) as twin:
        run = functools.partial(jobs.run, twin)
        starts: list[tuple[dict[str, float], tuple[int, int]]] = []
        if delays is not None:
            starts.append((base, inside(*delays)))
        else:
            # tau_e_phi is well marked in the linear scan, tau_e_y hardly (its valley is
            # flat): the scan's best n_ephi regions, each with the scan's n_ey and the
            # config's
            sc = scan_delays(runs, base, ey_rng, ep_rng, run=run)
            for nphi in sc.ephi_candidates():
                starts.append((base, (sc.best_ey(nphi), nphi)))
            if all(pair != cfg_pair for _, pair in starts):
                starts.append((base, cfg_pair))
        for (_, pair), pt in zip(starts, run(_job_start,
                                             [(v, pair, search) for v, pair in starts])):
            if pair not in cache or pt.cost < cache[pair].cost:
                cache[pair] = pt
            if best is None or pt.cost < best.cost:
                best = pt
        assert best is not None
        lines: list[list[_Point]] = []
        if search:
            # pattern search over the whole-tick grid, warm starts from the best: all eight
            # neighbours of the centre, then on to the best of them; it stops where none is
            # better (taking the first better neighbour instead is a third faster but ends
            # in worse local minima along the flat tau_e_y valley: pooled LFF K_e_phi 2.20)
            for _ in range(MAX_MOVES):
                centre = best
                pairs = [(centre.n_ey + di, centre.n_ephi + dj) for di, dj in _STEPS]
                pairs = [pair for pair in pairs if pair not in cache
                         and lo_ey <= pair[0] <= hi_ey and lo_ep <= pair[1] <= hi_ep]
                for pair, pt in zip(pairs, run(_job_neighbour,
                                               [(centre.x, pair) for pair in pairs])):
                    cache[pair] = pt
                    if pt.cost < best.cost:
                        best = pt
                if best is centre:
                    break
            # the profile through the best pair, for the delays' share of the standard
            # errors; the pattern search can stop in a local minimum of the long, flat
            # tau_e_y valley (a pooled FB fit at 0.24 s, K_t_phi 0.58, where 0.23 s was
            # lower): a lower pair on the profile is taken
            lines = delay_profile(search_prob, best, cache, ey_rng, ep_rng, plain=plain,
                                  run=run)
            best = min((p for line in lines for p in line), key=lambda p: p.cost,
                       default=best)
    # the final fit at the chosen pair, the noise model's parameters free
    x0 = best.x
    if search_prob is not prob:
        x0 = np.concatenate([best.x, [held[k] for k in NOISE]])
    final = _solve(prob, x0, best.n_ey, best.n_ephi, plain=plain)
    nfev = sum(p.nfev for p in cache.values()) + final.nfev
    evals = prob.n_eval + jobs.evals  # the final fit's, and the search's (``_Jobs``)
    return _result(prob, final, time.perf_counter() - t0, nfev, evals, lines)


class _Jobs(_Shared):
    """``_Shared`` and the search's problem, the open-loop pre-fit's and ``plain``: what
    the solves of a fit share (``pilot_models.twin``)."""

    def __init__(self, search: Problem, pre: Problem | None, plain: bool) -> None:
        super().__init__(search.runs)
        self.search, self.pre, self.plain = search, pre, plain


def _counted(jobs: _Jobs, work: Callable[[], object]) -> tuple[object, int, int]:
    """``work()`` and the evaluations of each problem it cost, those counters left as they
    were (so a job costs the same here and in the twin, and is counted once)."""
    s0 = jobs.search.n_eval
    p0 = jobs.pre.n_eval if jobs.pre is not None else 0
    value = work()
    n_s = jobs.search.n_eval - s0
    jobs.search.n_eval = s0
    n_p = 0
    if jobs.pre is not None:
        n_p = jobs.pre.n_eval - p0
        jobs.pre.n_eval = p0
    return value, n_s, n_p


def _bare(pt: _Point) -> _Point:
    """A search point without its Jacobian (only the final point's is read; a search
    point's is 5500 x 9 floats to carry back from the twin)."""
    pt.jac = None
    return pt


def _job_start(jobs: _Jobs, v: dict[str, float], pair: tuple[int, int], search: bool):
    def work():
        x0 = jobs.search.start_vector(v)
        if jobs.pre is not None:
            x0 = _solve(jobs.pre, jobs.pre.start_vector(v), *pair, loose=True,
                        plain=jobs.plain).x
        return _bare(_solve(jobs.search, x0, *pair, loose=search, plain=jobs.plain))
    return _counted(jobs, work)


def _job_neighbour(jobs: _Jobs, x: np.ndarray, pair: tuple[int, int]):
    return _counted(jobs, lambda: _bare(_solve(jobs.search, x, *pair, loose=True,
                                               plain=jobs.plain)))


def _job_chain(jobs: _Jobs, x: np.ndarray, pairs: list[tuple[int, int]],
               known: dict[tuple[int, int], _Point]):
    """One chain of the delay profile: each pair warm from the one before it (``known``
    pairs taken as they are)."""
    def work():
        out = []
        x0 = x
        for pair in pairs:
            pt = known.get(pair)
            if pt is None:
                pt = _bare(_solve(jobs.search, x0, *pair, loose=True, plain=jobs.plain,
                                  max_nfev=PROFILE_NFEV))
            out.append(pt)
            x0 = pt.x
        return out
    return _counted(jobs, work)


@contextlib.contextmanager
def _twin(jobs: _Jobs, parallel: bool):
    """The fit's twin process when ``parallel`` and the machine has a second core, else
    None (the jobs run here)."""
    from pilot_models import twin as tw

    if not (parallel and tw.available()):
        yield None
        return
    with tw.Twin(jobs) as t:
        yield t


def delay_profile(prob: Problem, best: _Point, cache: dict[tuple[int, int], _Point],
                  ey_rng: Sequence[int], ep_rng: Sequence[int], *, plain: bool = False,
                  run: Callable | None = None) -> list[list[_Point]]:
    """The criterion profiled over the delay grid through ``best``: [the line of n_ey over
    the grid at best's n_ephi, the line of n_ephi within PROFILE_EPHI ticks at best's n_ey]
    (every tick near best, every PROFILE_STRIDE-th further out; a line is left out when
    its delay is fixed), each pair's continuous parameters fitted (the search's tolerance)
    warm from its neighbour towards ``best``; pairs already in ``cache`` are taken from
    it, new ones added. Lines sorted by the delay. The four chains (each delay up and
    down from best) are independent: ``run(fn, jobs)`` maps them (``_Shared.run``)."""
    chains: list[tuple[int, list[tuple[int, int]]]] = []  # (line, its pairs in order)
    n_lines = 0
    ep_near = [n for n in ep_rng if abs(n - best.n_ephi) <= PROFILE_EPHI]
    for axis, rng in ((0, list(ey_rng)), (1, ep_near)):
        if len(rng) < 2:
            continue
        centre = best.n_ey if axis == 0 else best.n_ephi
        for sign, end in ((1, rng[-1]), (-1, rng[0])):
            pairs = []
            n = centre
            while sign * (end - n) > 0:
                far = abs(n - centre) >= PROFILE_DENSE
                n = n + sign * (PROFILE_STRIDE if far else 1)
                n = min(n, end) if sign > 0 else max(n, end)
                pairs.append((n, best.n_ephi) if axis == 0 else (best.n_ey, n))
            chains.append((n_lines, pairs))
        n_lines += 1
    if run is None:
        run = functools.partial(_Jobs(prob, None, plain).run, None)
    args = [(best.x, pairs, {p: cache[p] for p in pairs if p in cache})
            for _, pairs in chains]
    lines: list[list[_Point]] = [[best] for _ in range(n_lines)]
    for (li, pairs), pts in zip(chains, run(_job_chain, args)):
        for pair, pt in zip(pairs, pts):
            cache.setdefault(pair, pt)
            lines[li].append(pt)
    return [sorted(line, key=lambda p: (p.n_ey, p.n_ephi)) for line in lines]


def _line_weights(line: Sequence[_Point], n: int, dt: float, min_points: int):
    """One profile line's finite pairs, which delay varies along it (0: tau_e_y, 1:
    tau_e_phi), that delay (s), each pair's log-likelihood below the best (N/2 ln(c/c_min))
    and its weight: the likelihood times the ticks it stands for (half way to its
    neighbours, the profile's stride), summing to 1; None with fewer than ``min_points``."""
    pts = [p for p in line if math.isfinite(p.cost) and p.cost > 0]
    if len(pts) < min_points:
        return None
    ny = np.array([p.n_ey for p in pts]) * dt
    nphi = np.array([p.n_ephi for p in pts]) * dt
    axis = 0 if np.ptp(ny) > 0 else 1
    d = ny if axis == 0 else nphi
    logc = np.log([p.cost for p in pts])
    ll = 0.5 * n * (logc - logc.min())
    edges = np.concatenate([[d[0]], (d[1:] + d[:-1]) / 2, [d[-1]]])
    w = np.maximum(np.diff(edges), 0.5 * dt) * np.exp(-ll)
    return pts, axis, d, ll, w / w.sum()


def delay_spread(lines: Sequence[Sequence[_Point]], n: int, n_free: int, dt: float
                 ) -> tuple[np.ndarray, float | None, float | None] | None:
    """The spread that the choice of delays adds, from the profile lines of
    ``delay_profile``: along each line, every pair weighted by its likelihood relative to
    the line's best, exp(-(N/2) ln(c/c_min)) for a residual sum of squares c over N
    samples (a Gaussian, white residual: exact for pem, approximate for open and closed).
    Returns the weighted variances of the free parameters summed over the lines and the
    standard deviations of tau_e_y_s and tau_e_phi_s (None: no line for it), or None when
    there is no line."""
    var = np.zeros(n_free)
    sd: dict[int, float] = {}
    for line in lines:
        got = _line_weights(line, n, dt, 2)
        if got is None:
            continue
        pts, axis, d, _, w = got
        x = np.array([p.x[:n_free] for p in pts])
        var += w @ (x - w @ x) ** 2
        sd[axis] = float(np.sqrt(w @ (d - w @ d) ** 2))
    if not sd:
        return None
    return var, sd.get(0), sd.get(1)


#: ``delay_ridge``: the pairs of a profile line within this many log-likelihood units of
#: its best (2: about a 95 % interval of one parameter) bound the valley it reports.
RIDGE_LOGLIK = 2.0
#: ``delay_ridge`` warns for a parameter when its delay share of the variance exceeds
#: this fraction of the whole: its value is then mostly where the valley is lowest.
RIDGE_SHARE = 0.5


def delay_ridge(lines: Sequence[Sequence[_Point]], n: int, free: Sequence[str], dt: float,
                sandwich_var: np.ndarray) -> dict:
    """What the criterion's valley along each delay (the profile lines of
    ``delay_profile``) does to the continuous parameters: per delay, the interval of its
    pairs within RIDGE_LOGLIK log-likelihood units of the line's best, each parameter's
    range over those pairs, the likelihood-weighted correlation of each parameter with
    the delay along the line, and each parameter's share of its variance that the delay's
    choice contributes (against ``sandwich_var``, the variance at fixed delays)."""
    out: dict = {}
    for line in lines:
        got = _line_weights(line, n, dt, 3)
        if got is None:
            continue
        pts, axis, d, ll, w = got
        key = "tau_e_y_s" if axis == 0 else "tau_e_phi_s"
        x = np.array([p.x[: len(free)] for p in pts])
        near = ll <= RIDGE_LOGLIK
        dm = d - w @ d
        xm = x - w @ x
        var_d = float(w @ dm**2)
        var_x = w @ xm**2
        cov = w @ (xm * dm[:, None])
        corr = np.where((var_x > 0) & (var_d > 0), cov / np.sqrt(np.maximum(var_x * var_d,
                                                                             1e-300)), 0.0)
        share = var_x / np.maximum(var_x + sandwich_var, 1e-300)
        out[key] = {
            "interval_s": [float(d[near].min()), float(d[near].max())],
            "range": {k: [float(x[near, i].min()), float(x[near, i].max())]
                      for i, k in enumerate(free)},
            "correlation": {k: float(c) for k, c in zip(free, corr)},
            "delay_share": {k: float(v) for k, v in zip(free, share)},
        }
    return out


#: The parameters ``ridge_warnings`` speaks for: the paper's question (every parameter's
#: ridge numbers are in the result's ``ridge``).
RIDGE_WARN = ("K_t_y", "K_t_phi")


def ridge_warnings(ridge: dict) -> list[str]:
    """A warning for each feedforward gain whose uncertainty is mostly the choice of a
    delay along a flat valley of the criterion (``delay_ridge``), with the numbers: the
    data do not separate the gain from that delay."""
    out = []
    for k in RIDGE_WARN:
        parts = []
        for delay, r in ridge.items():
            share = r["delay_share"].get(k)
            if share is None or share <= RIDGE_SHARE:
                continue
            lo_d, hi_d = r["interval_s"]
            lo, hi = r["range"][k]
            parts.append(f"over {delay} {lo_d:.2f}..{hi_d:.2f} s it runs {lo:.3f}..{hi:.3f} "
                         f"(correlation {r['correlation'][k]:+.2f}; {100 * share:.0f} % of "
                         "its variance)")
        if parts:
            out.append(f"{k} trades against the delays along a flat valley of the criterion "
                       f"(pairs within {RIDGE_LOGLIK:g} log-likelihood units of the best): "
                       + "; ".join(parts) + ": these data do not separate them, so its value "
                       "is where the valley happens to be lowest; read it with its standard "
                       "error")
    return out


def _result(prob: Problem, pt: _Point, seconds: float, nfev: int, evals: int,
            lines: Sequence[Sequence[_Point]] = ()) -> FitResult:
    runs = prob.runs
    r0 = runs[0]
    v = prob.values(pt.x)
    params = {k: v[k] for k in CONTINUOUS}
    params["tau_e_y_s"] = pt.n_ey * r0.dt
    params["tau_e_phi_s"] = pt.n_ephi * r0.dt
    params = {k: float(params[k]) for k in NAMES}
    converged = pt.status > 0 and math.isfinite(pt.cost)
    if pt.status == 0:
        pt.message = f"no convergence within {pt.nfev} evaluations"
    message = pt.message if not converged else "converged"
    stderr: dict[str, float | None] = dict.fromkeys(NAMES)
    cov = None
    lags = 0
    ridge: dict = {}
    if converged and pt.jac is not None:
        resid = prob.residuals(pt.x, pt.n_ey, pt.n_ephi)
        jac = np.asarray(pt.jac)
        cov_all, lags = hac_covariance(jac, resid, prob.sizes)
        cov = cov_all[: prob.n_free, : prob.n_free]
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
        # the model's own columns must be of full rank (the noise model's vanish when the
        # data are noise-free: pinv leaves them out of the model's block)
        jm = jac[:, : prob.n_free]
        if not np.all(np.isfinite(se)) or np.linalg.matrix_rank(jm) < jm.shape[1]:
            converged = False
            message = "the parameters are not identifiable from these data (singular Jacobian)"
        # the delays are chosen, not known: add the spread of the estimates along the
        # criterion's profile over the delay grid, weighted by likelihood (``delay_spread``)
        spread = delay_spread(lines, sum(prob.sizes), prob.n_free, r0.dt)
        ridge = delay_ridge(lines, sum(prob.sizes), prob.free, r0.dt, se**2)
        if spread is not None:
            se = np.sqrt(se**2 + spread[0])
            for k, s in zip(("tau_e_y_s", "tau_e_phi_s"), spread[1:]):
                if k not in prob.fixed and s is not None:
                    stderr[k] = s
        for k, s in zip(prob.free, se):
            stderr[k] = float(s)
    active = pt.active if pt.active is not None else np.zeros(pt.x.size)
    at_bounds = []
    near_bounds = []  # within one standard error of a bound, not at it
    for k, x, act in zip(prob.free, pt.x, active):
        lo, hi = BOUNDS[k]
        if act != 0 or np.isclose(x, lo) or np.isclose(x, hi):
            at_bounds.append(k)
        elif stderr.get(k) is not None and min(x - lo, hi - x) < stderr[k]:
            near_bounds.append(k)
    ey_max = r0.ticks(DELAY_MAX_S["tau_e_y_s"])
    ep_max = r0.ticks(DELAY_MAX_S["tau_e_phi_s"])
    if "tau_e_y_s" not in prob.fixed and pt.n_ey == ey_max:
        at_bounds.append("tau_e_y_s")
    if "tau_e_phi_s" not in prob.fixed and pt.n_ephi in (0, ep_max):
        at_bounds.append("tau_e_phi_s")
    warnings = []
    stop_contact = {}
    for r, size in zip(runs, prob.sizes):
        share = stop_share(r)
        if share > 0.0:
            stop_contact[r.name] = share
            warnings.append(stop_warning(r.name, share, int(round(share * (r.n - r.start))),
                                         r.n - r.start - size))
    for k in at_bounds:
        warnings.append(f"{k} = {params[k]:.4g} is at the bound of its search range: the "
                        "criterion is lowest there, not at a minimum inside it (the value "
                        "and its standard error are not an estimate)")
    for k in near_bounds:
        b = min(BOUNDS[k], key=lambda v: abs(v - params[k]))
        warnings.append(f"{k} = {params[k]:.4g} is within one standard error "
                        f"({stderr[k]:.3g}) of the bound {b:g} of its search range: the bound, "
                        "not the data, limits it")
    at_bounds = at_bounds + near_bounds
    warnings.extend(ridge_warnings(ridge))
    # VAF of the model simulated from the measured inputs, and of the whole loop
    sim_prob = Problem(runs, "open", {})
    x_full = np.array([v[k] for k in CONTINUOUS])
    vaf = _vaf(runs, sim_prob.simulate(x_full, pt.n_ey, pt.n_ephi))
    closed = Problem(runs, "closed", {})
    vaf_cl = _vaf(runs, closed.simulate(x_full, pt.n_ey, pt.n_ephi))
    return FitResult(
        runs=[r.name for r in runs], method=prob.method, params=params, stderr=stderr,
        fixed=sorted(prob.fixed), vaf=vaf, vaf_closed_loop=vaf_cl, converged=converged,
        message=message, cost=pt.cost, n_samples=sum(prob.sizes),
        delays_ticks={"tau_e_y_s": pt.n_ey, "tau_e_phi_s": pt.n_ephi}, at_bounds=at_bounds,
        hac_lags=lags, nfev=nfev, evaluations=evals, seconds=seconds,
        noise_model={k: float(a) for k, a in zip(prob.noise, pt.x[prob.n_free:])},
        cov=cov, free=list(prob.free), stop_contact=stop_contact, warnings=warnings,
        ridge=ridge,
    )


def _vaf(runs: Sequence[FitRun], sims: Sequence[np.ndarray]) -> float:
    num = den = 0.0
    for r, uh in zip(runs, sims):
        u = r.u[r.start:]
        e = u - uh[r.start:]
        num += float(e @ e)
        den += float(u @ u)
    if not math.isfinite(num) or den == 0.0:
        return float("nan")
    return (1.0 - num / den) * 100.0


# ----------------------------------------------------------------------------- frequency


def parameters_of(result: FitResult, run: FitRun):
    """The fitted set as ``theory.PilotParameters`` (Eq. 19's numbers)."""
    from pilot_models.theory import PilotParameters

    p = result.params
    return PilotParameters(
        K_t_y=p["K_t_y"], K_t_phi=p["K_t_phi"], K_e_phi=p["K_e_phi"],
        tau_e_phi_s=p["tau_e_phi_s"], K_e_y=p["K_e_y"], T_e_y_s=p["T_e_y_s"],
        tau_e_y_s=p["tau_e_y_s"], omega_nms=p["omega_nms"], zeta_nms=p["zeta_nms"],
        K_c_phi_inverse=run.K_c_phi_inverse, K_c_y_inverse=run.K_c_y_inverse,
        K_c_y=float(run.plant[_KCY]),
    )


#: The band over which the fitted model's Y_ft+ey is compared with the ARX estimate
#: (rad/s): where f_t and f_dphi excite the loop (README, Fig. 8).
BAND = (0.3, 6.0)
#: The ARX is called the poorer description of u in the comparison when it leaves out
#: more of u than the fitted model (100 - VAF, simulated, Eq. 22) by more than
#: ARX_POORER_VAF points, or by more than ARX_POORER_SHARE of what it leaves out (and at
#: least ARX_POORER_FLOOR points): with remnant the first decides (RLFF seed 0 at
#: ARX(4,3): 23.8 against 16.7 %); noise-free, the model leaves out nothing and the
#: second does (RLFF at ARX(4,4): 0.8 % left out, VAF 99.2 %, and 11.6 dB / 110 deg off
#: Eq. 19; at ARX(4,5) 1e-7 %, on it)
ARX_POORER_VAF = 1.0
ARX_POORER_SHARE = 0.5
ARX_POORER_FLOOR = 0.05


def arx_is_poorer(arx_vaf: float, model_vaf: float | None) -> bool:
    """Whether the ARX describes u less well than the fitted model (``ARX_POORER_*``)."""
    if model_vaf is None or not math.isfinite(arx_vaf):
        return not math.isfinite(arx_vaf)
    arx_miss, model_miss = 100.0 - arx_vaf, 100.0 - model_vaf
    return arx_miss - model_miss > max(ARX_POORER_FLOOR,
                                       min(ARX_POORER_VAF, ARX_POORER_SHARE * arx_miss))


def arx_comparison(result: FitResult, runs: Sequence[FitRun], na: int = 4, nb: int = 3,
                   w: np.ndarray | None = None) -> dict:
    """The fitted model's Y_ft+ey (Eq. 19) against the ARX estimate (the complex mean of
    the runs' (B_ft + B_ey)/A at the delays of the delay rule, its pairs searched along
    the axes through the best common delay: ``arx.choose_delays(search="axes")``, a tenth
    of the whole grid's time, where the grid would be half a fit's; it is what lets
    ARX(4, 5) represent noise-free RLFF, 0.03 dB / 1.6 deg from Eq. 19 at (0, 15), SPEC 9),
    on a frequency grid, and the largest mismatch over ``BAND`` (dB, deg)."""
    from pilot_models import theory as th
    from pilot_models.arx import NK_MAX, ArxData, choose_delays

    w = th.frequency_grid(0.1, 30.0, 60) if w is None else np.asarray(w)
    frf = []
    arx = []
    for r in runs:
        with one_blas_thread():
            d = ArxData(r.u, r.frames[:, ch.F_T], r.frames[:, ch.E_Y], start=r.start,
                        na_max=na, lags_ft=(0, NK_MAX + nb - 1), lags_ey=(0, NK_MAX + nb - 1),
                        dt=r.dt)
            m = choose_delays(d, na, nb, search="axes").model
        arx.append({"nk_ft": m.nk_ft, "nk_ey": m.nk_ey, "vaf": m.vaf, "stable": m.stable})
        frf.append(th.arx_responses(m, w)[2])
    est = np.mean(frf, axis=0)
    model = th.theory_ft_ey(w, parameters_of(result, runs[0]))
    band = (w >= BAND[0]) & (w <= BAND[1])
    db, deg = th.mismatch(model[band], est[band]) if band.any() else (math.nan, math.nan)
    # which of the two describes u better, on the same window (both simulated, Eq. 22):
    # an ARX that describes it less well than the model (RLFF at n_b = 3, SPEC 9) makes
    # the mismatch its own as much as the model's, and a larger order may remove it
    unstable = sum(1 for a in arx if not a["stable"])
    arx_vaf = float(np.mean([a["vaf"] for a in arx]))
    model_vaf = result.vaf
    poorer = "arx" if unstable or arx_is_poorer(arx_vaf, model_vaf) else None
    return {
        "w": w.tolist(), "band_rad_s": list(BAND),
        "model": {"mag_db": th.magnitude_db(model).tolist(),
                  "phase_deg": th.phase_deg(model).tolist()},
        "arx": {"mag_db": th.magnitude_db(est).tolist(),
                "phase_deg": th.phase_deg(est, model).tolist(),
                "na": na, "nb": nb, "runs": arx},
        "mismatch_db": db, "mismatch_deg": deg,
        "arx_vaf": arx_vaf, "model_vaf": model_vaf, "poorer": poorer,
        "arx_unstable_runs": unstable,
    }


# ----------------------------------------------------------------------------- studies


def truth_of(cfg: PilotConfig, model: str) -> dict[str, float]:
    """The parameters of the config's set ``model`` (what a fit of its runs should find)."""
    pc = cfg.pilot
    ff = pc.sets[model]
    return {"K_e_phi": pc.K_e_phi, "tau_e_phi_s": pc.tau_e_phi_s, "K_e_y": pc.K_e_y,
            "T_e_y_s": pc.T_e_y_s, "tau_e_y_s": pc.tau_e_y_s, "omega_nms": pc.omega_nms,
            "zeta_nms": pc.zeta_nms, "K_t_y": ff.K_t_y, "K_t_phi": ff.K_t_phi}


def model_runs(cfg: PilotConfig, model: str, seeds: Sequence[int],
               duration_s: float | None = None) -> list[FitRun]:
    """Runs of a model pilot with remnant from the batch kernel (the samples of
    ``lrsim headless --pilot MODEL --seed S``), as FitRuns."""
    from pilot_models.batch import simulate

    return [FitRun.from_frames(simulate(cfg, model, remnant=True, seed=int(s),
                                        duration_s=duration_s), cfg, f"{model}-{s}")
            for s in seeds]


def information_bound(runs: Sequence[FitRun], truth: dict[str, float],
                      noise: dict[str, float] | None = None, *,
                      delays: bool = False) -> dict[str, float]:
    """The Cramer-Rao bound of pem at the true parameters, as estimated from these runs:
    the standard deviation below which no unbiased estimator of each continuous parameter
    can go, sqrt(diag(s2 (J'J)^-1)) of the whitened residual at the truth (pem's criterion
    is the exact likelihood: e_y and phi are the known plant's response to f_t, f_dphi and
    the past u, so the record's density is the product of u's one-step densities; the
    noise model's omega_n, zeta_n are nuisance parameters). With the delays known
    (default); ``delays=True`` adds them as unknowns, their columns the central difference
    of the residual over one tick either side (one-sided at 0), which is the bound of the
    continuous-delay model, an approximation for whole ticks, and gives their own sd too.
    inf where J'J is singular (a parameter these runs do not determine). ``noise``:
    omega_n, zeta_n (default the runs' config). Why: a target tighter than this is a draw,
    whatever the estimator."""
    runs = list(runs)
    r0 = runs[0]
    dt = r0.dt
    n_ey, n_ephi = r0.ticks(truth["tau_e_y_s"]), r0.ticks(truth["tau_e_phi_s"])
    prob = Problem(runs, "pem", {"tau_e_y_s": n_ey * dt, "tau_e_phi_s": n_ephi * dt})
    x = prob.start_vector({**r0.defaults, **truth, **(noise or {})})
    resid = prob.residuals(x, n_ey, n_ephi)
    jac = prob.jacobian(x, n_ey, n_ephi)
    if delays:
        def column(up: tuple[int, int], down: tuple[int, int]) -> np.ndarray:
            lo = down if min(down) >= 0 else (n_ey, n_ephi)
            steps = (up[0] - lo[0]) + (up[1] - lo[1])
            return (prob.residuals(x, *up) - prob.residuals(x, *lo)) / (steps * dt)

        jac = np.column_stack([jac, column((n_ey + 1, n_ephi), (n_ey - 1, n_ephi)),
                               column((n_ey, n_ephi + 1), (n_ey, n_ephi - 1))])
    s2 = float(resid @ resid) / resid.size
    info = jac.T @ jac
    if np.linalg.cond(info) > 1e14:
        sd = np.full(info.shape[0], math.inf)
    else:
        sd = np.sqrt(np.maximum(np.diag(s2 * np.linalg.inv(info)), 0.0))
    out = {k: float(v) for k, v in zip(prob.free, sd[: prob.n_free])}
    if delays:
        out["tau_e_y_s"], out["tau_e_phi_s"] = float(sd[-2]), float(sd[-1])
    return out


def within_chance(sd: float, tol: float) -> float:
    """The chance that an unbiased, normally distributed estimate with this standard
    deviation lands within +-tol of the truth."""
    return math.erf(tol / (sd * math.sqrt(2.0))) if sd > 0 else 1.0


def compare_methods(cfg: PilotConfig, models: Sequence[str] = ("FB", "RFF", "LFF", "RLFF"),
                    seeds: Sequence[int] = range(10), methods: Sequence[str] = METHODS,
                    duration_s: float | None = None, progress=None) -> dict:
    """Each method on model data: per model, the per-run estimates' mean minus the truth
    (bias), their spread (std over seeds) and the median reported stderr, per parameter."""
    out: dict = {"seeds": list(seeds), "models": {}}
    for model in models:
        runs = model_runs(cfg, model, seeds, duration_s)
        truth = truth_of(cfg, model)
        out["models"][model] = {"truth": truth}
        for method in methods:
            t0 = time.perf_counter()
            res = [fit(r, method) for r in runs]
            ok = [x for x in res if x.converged]
            est = {k: np.array([x.params[k] for x in ok]) for k in NAMES}
            se = {k: [x.stderr[k] for x in ok if x.stderr[k] is not None] for k in NAMES}
            out["models"][model][method] = {
                "converged": len(ok), "seconds": time.perf_counter() - t0,
                "bias": {k: float(est[k].mean() - truth[k]) if ok else None for k in NAMES},
                "spread": {k: float(est[k].std(ddof=1)) if len(ok) > 1 else None
                           for k in NAMES},
                "median_stderr": {k: float(np.median(se[k])) if se[k] else None
                                  for k in NAMES},
                "vaf": float(np.mean([x.vaf for x in ok])) if ok else None,
            }
            if progress is not None:
                progress(model, method, out["models"][model][method])
    return out


def bench_fit(cfg: PilotConfig, model: str = "RLFF", seed: int = 0,
              duration_s: float | None = None, repeats: int = 3,
              alt_repeats: int | None = None) -> dict:
    """The fit of one model run with the compiled kernels against the plain alternative,
    scipy ``least_squares`` with its own forward differences over the pure-Python
    simulation of the same model (``fit_kernels.*_py``): the same data, the same start
    (the output-error stage's result at the delays the whole fit chose) and the same
    criterion, medians of ``repeats``; and the whole ``fit`` (scan, starts, delay search,
    standard errors, start-up excluded; on one core, as ``lrsim fit --workers 1``) both
    ways, the plain one with every least-squares solve plain (its delay scan stays
    compiled); and the whole
    fit on two cores (``parallel``, as ``lrsim fit`` runs one run), which must give the
    same result. Returns the timings and the ratios."""
    import statistics

    run = model_runs(cfg, model, [seed], duration_s)[0]
    fit(run)  # warm-up: the compiled code loaded
    times = []
    res = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = fit(run)
        times.append(time.perf_counter() - t0)
    assert res is not None
    # the same fit with its independent jobs shared with a twin (``lrsim fit``'s default)
    twin_times = []
    res_twin = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res_twin = fit(run, parallel=True)
        twin_times.append(time.perf_counter() - t0)
    assert res_twin is not None
    same = res_twin.params == res.params and res_twin.stderr == res.stderr
    ny, nphi = res.delays_ticks["tau_e_y_s"], res.delays_ticks["tau_e_phi_s"]
    with one_blas_thread():
        pre = Problem([run], "open", {})
        x_open = _solve(pre, pre.start_vector(run.defaults), ny, nphi, loose=True).x
        x0 = np.concatenate([x_open, [run.defaults[k] for k in NOISE]])
        fast_prob = Problem([run], DEFAULT_METHOD, {})
        solve_times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            pt_fast = _solve(fast_prob, x0, ny, nphi)
            solve_times.append(time.perf_counter() - t0)
        prob_py = Problem([run], DEFAULT_METHOD, {}, backend="python")
        alt_times = []
        pt = None
        for _ in range(alt_repeats or repeats):
            t0 = time.perf_counter()
            pt = _solve(prob_py, x0, ny, nphi, plain=True)
            alt_times.append(time.perf_counter() - t0)
    assert pt is not None
    whole_alt = []
    res_alt = None
    for _ in range(alt_repeats or repeats):
        t0 = time.perf_counter()
        res_alt = fit(run, backend="python", plain=True)
        whole_alt.append(time.perf_counter() - t0)
    assert res_alt is not None
    agree = float(np.max(np.abs(pt.x[: fast_prob.n_free] - pt_fast.x[: fast_prob.n_free])))
    agree_whole = max(abs(res_alt.params[k] - res.params[k]) for k in NAMES)
    solve = statistics.median(solve_times)
    alt = statistics.median(alt_times)
    whole = statistics.median(times)
    return {
        "model": model, "seed": seed, "samples": run.n, "method": DEFAULT_METHOD,
        "delays_ticks": [ny, nphi], "fit_s": whole, "solve_s": solve,
        "fit_two_cores_s": statistics.median(twin_times),
        "two_cores_ratio": whole / statistics.median(twin_times),
        "two_cores_same_result": bool(same),
        "plain_scipy_python_s": alt, "ratio": alt / solve,
        "whole_fit_plain_s": statistics.median(whole_alt),
        "whole_ratio": statistics.median(whole_alt) / whole,
        "whole_max_param_difference": float(agree_whole),
        "repeats": repeats, "alt_repeats": alt_repeats or repeats,
        "solve_nfev": pt_fast.nfev, "alt_nfev": pt.nfev,
        "max_param_difference": agree,
    }


__all__ = [
    "BAND", "BOUNDS", "CONTINUOUS", "DEFAULT_METHOD", "FitError", "FitResult",
    "FitRun", "METHODS", "MIN_WINDOW_S", "NAMES", "Problem", "ScanResult", "arx_comparison",
    "bench_fit", "check_fixed", "check_run", "compare_methods", "fit", "hac_covariance",
    "information_bound", "within_chance",
    "NOISE", "model_runs", "truth_of", "parameters_of", "scan_delays", "stop_share",
]
