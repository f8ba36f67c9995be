"""The run's timeline (SPEC §1): run-in, measurement window, onsets and the countdown, as pure
functions of t and of the tick index."""

from __future__ import annotations

import math
from dataclasses import dataclass

from plant.config import PlantConfig
from plant.measures import measurement_start_tick


@dataclass(frozen=True)
class Timeline:
    rate_hz: float
    n_ticks: int
    measurement_start_s: float
    onsets_s: tuple[float, ...]
    reposition_s: float
    countdown_s: float

    @classmethod
    def from_config(cls, cfg: PlantConfig, duration_s: float | None = None) -> Timeline:
        return cls(
            rate_hz=cfg.timing.rate_hz,
            n_ticks=cfg.timing.ticks(duration_s),
            measurement_start_s=cfg.timing.measurement_start_s,
            onsets_s=tuple(cfg.target.onsets_s),
            reposition_s=cfg.target.reposition_s,
            countdown_s=cfg.target.countdown_s,
        )

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def duration_s(self) -> float:
        return self.n_ticks / self.rate_hz

    @property
    def measurement_start_tick(self) -> int:
        return measurement_start_tick(self.measurement_start_s, self.rate_hz, self.n_ticks)

    def tick_of(self, t: float) -> int:
        return int(round(t * self.rate_hz))

    def countdown(self, t: float) -> int:
        """Whole seconds left to the next onset while within countdown_s of it (5, 4, ... 1);
        0 when no countdown is shown (it vanishes at the onset)."""
        for onset in self.onsets_s:
            left = onset - t
            if 0.0 < left <= self.countdown_s + 1e-12:
                return int(math.ceil(left - 1e-9))
        return 0

    def events(self) -> dict[int, list[tuple[str, dict]]]:
        """Timeline events by tick: measurement start, countdown starts, onsets, ends."""
        ev: dict[int, list[tuple[str, dict]]] = {}

        def add(t: float, name: str, **data) -> None:
            k = self.tick_of(t)
            if 0 <= k < self.n_ticks:
                ev.setdefault(k, []).append((name, data))

        add(self.measurement_start_s, "measurement_start")
        for i, onset in enumerate(self.onsets_s):
            add(onset - self.countdown_s, "countdown_start", reposition=i + 1)
            add(onset, "onset", reposition=i + 1)
            add(onset + self.reposition_s, "reposition_end", reposition=i + 1)
        return ev
