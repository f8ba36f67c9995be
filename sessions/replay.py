"""Replay: a recorded run flown again by the same loop, with the recorded stick as its source.

``verify`` re-simulates a run headless from its recorded stick (and, for a model-pilot run,
also with the model pilot and its recorded seed) and holds the result to the file bit for
bit: the plant is a pure step, so any difference means the file, the code or the
configuration changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.loop import Outcome, RunAborted, SinkBase, run
from plant import channels as ch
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


def replay_run(
    data: RunData, clock, sinks: list, *, meta: dict | None = None, config=None,
    plant=None,
) -> Outcome:
    """Fly a recorded run again through the loop with ``clock`` and ``sinks`` (a display
    sink for watching, a motion publisher, a recorder, a capture for verifying).

    ``config`` defaults to the recorded one; pass one whose physics sections are the
    recorded ones (e.g. with the local ``display`` and ``motion`` sections) to watch or
    stream the run with this lab's settings."""
    r = data.run
    seed = r.get("seed") if isinstance(r.get("seed"), int) else 0
    return run(
        config if config is not None else data.config, clock, ReplaySource(data), sinks,
        seed=seed, duration_s=replay_duration_s(data), plant=plant,
        meta={"replay_of": data.path, **(meta or {})},
    )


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


def _first_difference(
    data: RunData, frames: np.ndarray, n: int, names: tuple[str, ...], mode: str
) -> Difference | None:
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


def verify(path: str | Path) -> VerifyResult:
    """Re-simulate a recorded run and compare it bit for bit; the first differing tick and
    channel if any. A torn file is verified over the ticks it holds."""
    from app.clock import SimClock

    data = read_run(path)
    cfg = data.config
    n = data.n_ticks
    notes = list(data.notes)
    res = VerifyResult(ok=True, path=str(path), ticks=n, modes=[], notes=notes)
    if n == 0:
        res.ok = False
        notes.append("no ticks on disk to verify")
        return res
    cap = FrameCapture(n)
    replay_run(data, SimClock(cfg.timing.rate_hz), [cap])
    res.modes.append("stick")
    candidates = []
    if cap.n < n:
        candidates.append(Difference(cap.n, "ticks", float(n), float(cap.n), "stick"))
    d = _first_difference(data, cap.frames, min(n, cap.n), VERIFY_CHANNELS, "stick")
    if d is not None:
        candidates.append(d)
    r = data.run
    if r.get("input") == "model":
        from pilot_models.model_pilot import ModelPilot

        seed = r.get("seed") if isinstance(r.get("seed"), int) else 0
        source = ModelPilot(cfg, model=r.get("pilot"), remnant=bool(r.get("remnant")))
        cap2 = FrameCapture(n)
        run(cfg, SimClock(cfg.timing.rate_hz), source, [cap2], seed=seed,
            duration_s=n / data.rate_hz)
        res.modes.append("model")
        names = VERIFY_CHANNELS + ("stick",) + (("remnant",) if "remnant" in data.channels
                                                 else ())
        d = _first_difference(data, cap2.frames, n, names, "model")
        if d is not None:
            candidates.append(d)
    if candidates:
        res.ok = False
        res.first = min(candidates, key=lambda c: c.tick)
    checksum = [s for s in data.notes if "fails its checksum" in s]
    if checksum:
        res.ok = False
    return res
