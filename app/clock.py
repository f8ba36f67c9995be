"""Clocks for the loop. ``SimClock`` runs as fast as it can (headless runs, sweeps, replay
verification); the lab's wall clock lives beside it with the same two methods."""

from __future__ import annotations

import time


class SimClock:
    """Simulated time: no waiting. ``wait`` returns the real monotonic time since start, so
    a headless run's ``wall`` channel shows how fast it went."""

    realtime = False

    def __init__(self, rate_hz: float = 100.0) -> None:
        self.dt = 1.0 / rate_hz
        self._t0 = 0.0
        self.late_ticks = 0

    def start(self) -> None:
        self._t0 = time.perf_counter()

    def wait(self, k: int) -> float:
        return time.perf_counter() - self._t0

    def stats(self) -> dict:
        return {"clock": "simulated", "late_ticks": 0}
