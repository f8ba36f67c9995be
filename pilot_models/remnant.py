"""The remnant's white noise as a spectral density (SPEC §7), and its one-off calibration.

The remnant is n = H_n(s) w (Eq. 20) with w zero-mean white noise of intensity q
(``remnant.intensity``, rad² s): E[w(t) w(t + τ)] = q δ(τ), a two-sided power spectral
density q that does not depend on the tick rate.

Discretisation (the one the kernels use, SPEC §7: one draw per tick, held over the tick).
A sequence w_k of independent draws of variance σ², each held for dt, has the
autocorrelation σ² (1 − |τ|/dt) for |τ| < dt (random tick phase), whose integral is σ² dt,
and the spectral density σ² dt · sinc²(ω dt / 2). Setting σ² dt = q gives

    variance per tick  σ² = q / dt,

the same density q at low frequency for any dt. H_n (ω_n = 12.7 rad/s) passes only
frequencies where sinc² is close to 1: var(n) from the discrete Lyapunov equation of the
exact ZOH step of H_n equals the continuous-time value q · C P Cᵀ (A P + P Aᵀ + B Bᵀ = 0)
within 0.09 % at 100 Hz and 0.02 % at 200 Hz (a test holds both rates to it). The kernels
take σ w_k with w_k ~ N(0, 1) from the run's PCG64 stream; ``pack_pilot`` folds σ into the
filter's input vector, so the loop's model pilot and the batch kernel get the same numbers.

Run files recorded before the intensity existed drew w with unit variance per tick; reading
them, ``sessions.runfile`` fills intensity = dt = 1 / rate_hz, for which σ is exactly 1.0.

Calibration (SPEC §7, the paper's "approximately 15 % of the variance of the total control
signal u"): ``calibrate`` finds q such that var(n)/var(u) over the measurement window,
averaged over the runs of each model (seeds 0..N-1) and then over the four models at the
configured disturbance (K_dφ = 4), is 15 %. Rerun it with

    lrsim calibrate remnant [--seeds 200] [--config FILE] [--json]

and put the value it prints into ``remnant.intensity`` of ``app/default.yaml``. With the
defaults (100 Hz, K_dφ = 4, seeds 0..199) it found q = 0.02464 rad² s (unit variance per tick
at 100 Hz was q = 0.01 and gave 9.4 %); per model FB 15.9 %, RFF 13.2 %, LFF 17.1 %,
RLFF 13.8 %. var(n) does not depend on the tick rate, but var(u) does a little (u is held
over a tick, so the sampled loop differs slightly with the rate): at 200 Hz the same q gives 15.9 %
over the same 200 seeds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from pilot_models.config import DEFAULT_SETS, PilotConfig
from plant import channels as ch
from plant.measures import measurement_start_tick
from plant.protocols import SinkBase

MODELS = tuple(DEFAULT_SETS)  # the calibration averages over Table 1's four models
#: The paper's share of var(u) that is remnant (Eq. 20 text).
TARGET_RATIO = 0.15
#: Runs per model of the calibration (seeds 0..N-1): the mean of 20 runs still varies by
#: about 0.004 from one set of seeds to the next, that of 200 by about 0.001.
CALIBRATION_SEEDS = 200


def noise_std(intensity: float, dt: float) -> float:
    """σ of the per-tick draw for white noise of spectral density ``intensity`` held over
    ticks of ``dt``: sqrt(intensity / dt) (module docstring)."""
    return math.sqrt(intensity / dt)


def continuous_variance(cfg: PilotConfig) -> float:
    """var(n) of Eq. 20 driven by continuous white noise of intensity remnant.intensity:
    q · C P Cᵀ with A P + P Aᵀ + B Bᵀ = 0 (the limit the held noise tends to as dt -> 0)."""
    from scipy.linalg import solve_continuous_lyapunov

    from plant.lti import remnant_filter

    r = cfg.remnant
    a, b, c = remnant_filter(r.K_n, r.omega_n, r.zeta_n)
    p = solve_continuous_lyapunov(a, -b @ b.T)
    return float(r.intensity * (c @ p @ c.T)[0, 0])


def with_intensity(cfg: PilotConfig, intensity: float) -> PilotConfig:
    return dataclasses.replace(cfg, remnant=dataclasses.replace(cfg.remnant, intensity=intensity))


class RemnantShare(SinkBase):
    """var(remnant) / var(u) over the measurement window (SPEC §7), as a sink taking the
    loop's frame blocks (pairwise-merged means and sums of squares, so a long run keeps no
    samples) or, through ``window_ratio``, a whole run's frames at once."""

    def __init__(self, start_tick: int = 0) -> None:
        self.k0 = start_tick
        self.n = 0
        self.mean = np.zeros(2)
        self.m2 = np.zeros(2)

    def start(self, run) -> None:
        self.__init__(run.timeline.measurement_start_tick)

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        x = rows[max(0, self.k0 - k0):][:, [ch.REMNANT, ch.U]]
        m = len(x)
        if m == 0:
            return
        mean = x.mean(axis=0)
        m2 = ((x - mean) ** 2).sum(axis=0)
        n = self.n + m
        d = mean - self.mean
        self.m2 = self.m2 + m2 + d * d * self.n * m / n
        self.mean = self.mean + d * m / n
        self.n = n

    def ratio(self) -> float:
        if self.n == 0 or self.m2[1] == 0.0:
            return float("nan")
        return float(self.m2[0] / self.m2[1])


def window_ratio(frames: np.ndarray, cfg: PilotConfig) -> float:
    """var(n) / var(u) over the measurement window of one run's frames."""
    share = RemnantShare(measurement_start_tick(cfg.timing.measurement_start_s,
                                                cfg.timing.rate_hz, len(frames)))
    share.on_block(0, frames)
    return share.ratio()


def ratios(
    cfg: PilotConfig, seeds: Sequence[int] = range(CALIBRATION_SEEDS),
    models: Sequence[str] = MODELS,
) -> dict[str, list[float]]:
    """var(n)/var(u) over the measurement window of each model's run for each seed
    (batch kernel, remnant on, the config's disturbance and intensity)."""
    from pilot_models.batch import simulate

    return {
        m: [window_ratio(simulate(cfg, m, remnant=True, seed=int(s)), cfg) for s in seeds]
        for m in models
    }


def mean_ratio(per_model: dict[str, list[float]]) -> float:
    """The calibration's measure: each model's mean over its runs, then the mean of those."""
    return float(np.mean([np.mean(v) for v in per_model.values()]))


@dataclasses.dataclass
class Calibration:
    intensity: float  # rad² s
    mean_ratio: float  # at that intensity
    per_model: dict[str, float]  # each model's mean ratio
    seeds: int
    rate_hz: float
    disturbance_gain: float
    evaluations: int

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def calibrate(
    cfg: PilotConfig,
    seeds: Sequence[int] = range(CALIBRATION_SEEDS),
    target: float = TARGET_RATIO,
    *,
    bracket: tuple[float, float] = (1e-5, 1.0),
    rtol: float = 1e-6,
) -> Calibration:
    """The intensity at which ``mean_ratio(ratios(...))`` equals ``target``: Brent's method
    on log(intensity) (the ratio rises monotonically with the intensity)."""
    from scipy.optimize import brentq

    seeds = list(seeds)
    evals = 0

    def miss(log_q: float) -> float:
        nonlocal evals
        evals += 1
        return mean_ratio(ratios(with_intensity(cfg, math.exp(log_q)), seeds)) - target

    lo, hi = math.log(bracket[0]), math.log(bracket[1])
    log_q = brentq(miss, lo, hi, xtol=rtol, rtol=rtol)
    q = math.exp(log_q)
    per = ratios(with_intensity(cfg, q), seeds)
    return Calibration(
        intensity=q, mean_ratio=mean_ratio(per),
        per_model={m: float(np.mean(v)) for m, v in per.items()}, seeds=len(seeds),
        rate_hz=cfg.timing.rate_hz, disturbance_gain=cfg.disturbance.gain, evaluations=evals,
    )
