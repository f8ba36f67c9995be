"""Replay: the recorded stick as an input source, and the comparison of a re-simulated run
with its file.

The run builder (``app.runs``) flies a replay through the same loop as every run, and
``app.runs.verify`` re-simulates a run headless from its recorded stick (and, for a
model-pilot run, also with the model pilot and its recorded seed) and holds the result to
the file bit for bit with ``first_difference``: the plant is a pure step, so any difference
means the file, the code or the configuration changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from plant import channels as ch
from plant.protocols import RunAborted, SinkBase
from sessions.runfile import RunData, read_run

#: Channels that a re-simulation must reproduce exactly (t and u too: both deterministic).
VERIFY_CHANNELS = ("t", "u", "phi", "y", "e_y", "f_t", "f_d")


class ReplaySource:
    """Source that moves the stick as it was recorded. It also fills the channels the
    original source filled (e.g. the remnant), copied from the file, so the replayed frames
    equal the recorded ones. Past the last recorded tick (a torn file) it ends the run."""

    kind = "replay"

    def __init__(self, data: RunData | str | Path) -> None:
        self.data = data if isinstance(data, RunData) else read_run(data)
        if "stick" not in self.data.channels:
            raise ValueError(f"{self.data.path}: no stick channel to replay")
        self._stick = self.data.channels["stick"]
        self.channels = tuple(c for c in self.data.channels if c not in ch.BASE_CHANNELS
                              and c in ch.INDEX)
        self._extra = [(ch.INDEX[c], self.data.channels[c]) for c in self.channels]
        self._n = len(self._stick)
        self._k = 0

    def reset(self, seed: int) -> None:
        self._k = 0

    def read(self, frame: np.ndarray) -> float:
        k = self._k
        if k >= self._n:
            raise RunAborted("end of recording")
        for i, col in self._extra:
            frame[i] = col[k]
        self._k = k + 1
        return float(self._stick[k])

    def close(self) -> None:
        pass

    def describe(self) -> dict:
        r = self.data.run
        return {
            "input": "replay",
            "replay_of": self.data.path,
            "original_input": r.get("input"),
            "original_pilot": r.get("pilot"),
        }


class FrameCapture(SinkBase):
    """Keeps every frame of a run (for comparing a re-simulation with a file)."""

    def __init__(self, n: int) -> None:
        self.frames = np.full((n, ch.N_CHANNELS), np.nan)
        self.n = 0

    def on_frame(self, k: int, frame: np.ndarray) -> None:
        if k < len(self.frames):
            self.frames[k] = frame
            self.n = k + 1


def replay_duration_s(data: RunData) -> float:
    """The run's planned length (its header), else what is on disk: a torn file's replay
    ends early with "end of recording"."""
    duration = data.run.get("duration_s")
    if not isinstance(duration, (int, float)) or isinstance(duration, bool) or duration <= 0:
        duration = data.n_ticks / data.rate_hz
    return float(duration)


@dataclass
class Difference:
    tick: int
    channel: str
    recorded: float
    replayed: float
    mode: str  # "stick" or "model"


@dataclass
class VerifyResult:
    ok: bool
    path: str
    ticks: int  # ticks compared
    modes: list[str]
    first: Difference | None = None
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        d = {"ok": self.ok, "path": self.path, "ticks": self.ticks, "modes": self.modes,
             "notes": self.notes}
        if self.first is not None:
            d["first_difference"] = self.first.__dict__
        return d


def first_difference(
    data: RunData, frames: np.ndarray, n: int, names: tuple[str, ...], mode: str
) -> Difference | None:
    """The earliest tick (of the first ``n``) at which a channel of ``names`` differs in its
    bits between the file and ``frames``."""
    best: Difference | None = None
    for name in names:
        if name not in data.channels:
            continue
        rec = np.ascontiguousarray(data.channels[name][:n])
        rep = np.ascontiguousarray(frames[:n, ch.INDEX[name]])
        diff = np.flatnonzero(rec.view(np.uint64) != rep.view(np.uint64))  # bits, NaN-safe
        if diff.size and (best is None or diff[0] < best.tick):
            k = int(diff[0])
            best = Difference(k, name, float(rec[k]), float(rep[k]), mode)
    return best
