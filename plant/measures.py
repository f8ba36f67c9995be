"""The task's measures over the measurement window (SPEC §8): RMS(e_y) and max|e_y|.

One implementation for every place that scores a run: the loop's score keeper (block by
block, as the frames arrive), the batch kernel, a run file read back, the reports.
"""

from __future__ import annotations

import math

import numpy as np


class WindowMeasures:
    """RMS(e_y) and max|e_y| over ticks >= ``start_tick``, accumulated block by block."""

    def __init__(self, start_tick: int) -> None:
        self.start_tick = int(start_tick)
        self.n = 0
        self.sum_sq = 0.0
        self.max_abs = 0.0

    def add(self, k0: int, e_y: np.ndarray) -> None:
        """The samples of ticks k0 .. k0 + len(e_y) - 1."""
        skip = self.start_tick - k0
        if skip >= len(e_y):
            return
        self.add_samples(e_y[max(0, skip) :])

    def add_samples(self, e: np.ndarray) -> None:
        """Samples that lie in the window."""
        if not len(e):
            return
        self.sum_sq += float(np.dot(e, e))
        self.n += len(e)
        m = float(np.max(np.abs(e)))
        if m > self.max_abs:
            self.max_abs = m

    def result(self) -> dict[str, float]:
        """``rms_ey_m``, ``max_ey_m`` (NaN when the window is empty) and ``samples``."""
        if not self.n:
            return {"rms_ey_m": math.nan, "max_ey_m": math.nan, "samples": 0}
        return {
            "rms_ey_m": float((self.sum_sq / self.n) ** 0.5),
            "max_ey_m": float(self.max_abs),
            "samples": self.n,
        }


def window_measures(e_y: np.ndarray, start_tick: int, *, finite_only: bool = False) -> dict:
    """The measures of a whole run's e_y (tick 0 first; ``finite_only``: leave out the NaN of
    ticks a torn or damaged file lacks). The sums are taken in one piece, not block by block
    as in the loop, so they may differ from the run's own in the last bit (1e-16)."""
    e = np.asarray(e_y, dtype=np.float64)[max(0, int(start_tick)) :]
    if finite_only:
        e = e[np.isfinite(e)]
    m = WindowMeasures(0)
    m.add_samples(e)
    return m.result()


def block_ticks(block_s: float, rate_hz: float) -> int:
    """The loop's block length in ticks (``timing.block_s``)."""
    return max(1, int(round(block_s * rate_hz)))


def measurement_start_tick(measurement_start_s: float, rate_hz: float, n_ticks: int) -> int:
    """The first tick of the measurement window of a run of ``n_ticks`` (never past its end)."""
    return min(int(n_ticks), int(round(measurement_start_s * rate_hz)))
