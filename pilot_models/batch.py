"""The batch kernel: a whole model-pilot run in one compiled call, for sweeps (Fig. 6) and
identification studies (Figs. 8-9). It calls the very same ``pilot_read_impl`` and
``tick_impl`` as the loop, so both give the same samples (a test holds them together)."""

from __future__ import annotations

import numpy as np

from app.config import Config
from pilot_models.model_pilot import (
    Q_REMNANT,
    NoiseStream,
    pack_pilot,
    pilot_read_impl,
    state_size,
)
from plant import channels as ch
from plant.helicopter import pack_plant, reset_impl, tick_impl
from plant.jit import njit


@njit
def simulate_kernel(p: np.ndarray, q: np.ndarray, w: np.ndarray, n: int) -> np.ndarray:
    """Frames (n, N_CHANNELS) of a run: plant vector p, pilot vector q, noise w (n values)."""
    out = np.zeros((n, ch.N_CHANNELS))
    cur = np.zeros(ch.N_CHANNELS)
    nxt = np.zeros(ch.N_CHANNELS)
    s = np.zeros(state_size(q))
    reset_impl(cur, p)
    for k in range(n):
        stick = pilot_read_impl(cur, s, q, w[k])
        tick_impl(k, cur, nxt, stick, p)
        out[k, :] = cur
        cur, nxt = nxt, cur
    return out


def simulate(
    cfg: Config,
    model: str | None = None,
    *,
    remnant: bool | None = None,
    seed: int = 0,
    gain: float | None = None,
    duration_s: float | None = None,
) -> np.ndarray:
    """One whole run of a model pilot; rows are frames (``plant.channels`` columns).

    ``gain`` overrides the disturbance gain K_dphi (deg) for sweeps without a new config.
    The ``wall`` column is 0 (no clock runs here).
    """
    p = pack_plant(cfg, gain)
    q = pack_pilot(cfg, model, remnant)
    n = cfg.timing.ticks(duration_s)
    w = NoiseStream(seed).take(n) if q[Q_REMNANT] else np.zeros(n)
    return simulate_kernel(p, q, w, n)


def metrics(frames: np.ndarray, cfg: Config) -> dict[str, float]:
    """RMS(e_y) and max|e_y| over the measurement window of a batch run (SPEC §8)."""
    k0 = min(len(frames), int(round(cfg.timing.measurement_start_s * cfg.timing.rate_hz)))
    e = frames[k0:, ch.E_Y]
    return {"rms_ey_m": float(np.sqrt(np.mean(e * e))), "max_ey_m": float(np.max(np.abs(e)))}
