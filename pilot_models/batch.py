"""The batch kernel: a whole model-pilot run in one compiled call, for sweeps (Fig. 6) and
identification studies (Figs. 8-9). It calls the very same ``pilot_read_impl`` and
``tick_core`` as the loop, so both give the same samples (a test holds them together).

The disturbance terms of each tick do not depend on the pilot, so a sweep over models and
seeds computes them once (``plant.helicopter.disturbance_table``, the loop's own function)
and keeps them in a small cache keyed by the packed plant vector.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from pilot_models.config import PilotConfig
from pilot_models.model_pilot import (
    Q_REMNANT,
    NoiseStream,
    pack_pilot,
    pilot_read_impl,
    state_size,
)
from plant import channels as ch
from plant.helicopter import disturbance_table, pack_plant, reset_impl, tick_core
from plant.jit import njit
from plant.measures import measurement_start_tick, window_measures

_TABLES: OrderedDict[tuple[bytes, int], np.ndarray] = OrderedDict()
_TABLES_MAX = 16


@njit
def simulate_kernel(
    p: np.ndarray, q: np.ndarray, w: np.ndarray, d: np.ndarray, n: int
) -> np.ndarray:
    """Frames (n, N_CHANNELS) of a run: plant vector p, pilot vector q, noise w (n values),
    disturbance table d (n rows from ``disturbance_table``)."""
    out = np.empty((n, ch.N_CHANNELS))
    cur = np.zeros(ch.N_CHANNELS)
    nxt = np.zeros(ch.N_CHANNELS)
    s = np.zeros(state_size(q))
    reset_impl(cur, p)
    for k in range(n):
        stick = pilot_read_impl(cur, s, q, w[k])
        tick_core(k, cur, nxt, stick, p, d[k, 0], d[k, 1], d[k, 2])
        for j in range(ch.N_CHANNELS):
            out[k, j] = cur[j]
            cur[j] = nxt[j]
    return out


def disturbance_terms(p: np.ndarray, n: int, *, cache: bool = True) -> np.ndarray:
    """The (n, 3) disturbance table of plant vector p, from the cache when it has it."""
    key = (p.tobytes(), n)
    table = _TABLES.get(key) if cache else None
    if table is None:
        table = disturbance_table(p, n)
        if cache:
            _TABLES[key] = table
            while len(_TABLES) > _TABLES_MAX:
                _TABLES.popitem(last=False)
    else:
        _TABLES.move_to_end(key)
    return table


def simulate(
    cfg: PilotConfig,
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
    return simulate_kernel(p, q, w, disturbance_terms(p, n), n)


def metrics(frames: np.ndarray, cfg: PilotConfig) -> dict[str, float]:
    """RMS(e_y) and max|e_y| over the measurement window of a batch run (SPEC §8)."""
    k0 = measurement_start_tick(cfg.timing.measurement_start_s, cfg.timing.rate_hz, len(frames))
    m = window_measures(frames[:, ch.E_Y], k0)
    return {"rms_ey_m": m["rms_ey_m"], "max_ey_m": m["max_ey_m"]}
