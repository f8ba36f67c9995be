"""The run's protocols: what a source, a sink and a clock are, what a run is (``RunInfo``)
and how it ended (``Outcome``), and ``RunAborted``.

They live in the lowest package because every layer implements them: the model pilot
(pilot_models), the joystick and the motion stream (io_devices), the recorder and the replay
source (sessions), the display and the loop (app). ``plant.checks`` holds their conformance
checks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from plant.timeline import Timeline


class RunAborted(Exception):
    """Raised by a source or sink to end the run early; ``reason`` goes into the record."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class Source(Protocol):
    """Anything that moves the stick: joystick, keyboard, mouse, model pilot, replay."""

    kind: str
    channels: tuple[str, ...]  # frame channels the source fills itself (e.g. "remnant")

    def reset(self, seed: int) -> None: ...

    def read(self, frame: np.ndarray) -> float:
        """The stick deflection (rad) at this tick, given the frame of state at t_k."""
        ...

    def close(self) -> None: ...

    def describe(self) -> dict: ...


class Sink(Protocol):
    """Listens to frames: recorder, motion publisher, scene, score keeper.

    ``on_frame`` gets a buffer that the loop reuses two ticks later: copy what you keep.
    """

    def start(self, run: RunInfo) -> None: ...

    # optional: ``before_first_tick()`` and ``after_last_tick()`` (see SinkBase)

    def on_event(self, k: int, name: str, data: dict) -> None: ...

    def on_frame(self, k: int, frame: np.ndarray) -> None: ...

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        """Frames k0 .. k0+len(rows)-1 as rows (``plant.channels`` columns); the array is
        reused for the next block: copy what you keep. The last block of a run may be short
        and always comes before ``close``."""
        ...

    def stats(self) -> dict:
        """Numbers this sink measured (render times, send counts), merged into the run's
        timing record before any sink is closed."""
        ...

    def close(self, outcome: Outcome) -> None: ...


class Clock(Protocol):
    realtime: bool
    speed: float  # run seconds per wall second (a replay at --speed X)
    origin: float  # time.perf_counter at wall 0, once started (tick k's wall w: origin + w/speed)

    # optional: ``prepare()``, on the ticking thread before the sinks start (a real-time
    # clock's requests to the OS, which take a while), and ``stop()`` (gives them back)
    def start(self) -> None: ...

    def wait(self, k: int) -> float:
        """Block until tick k is due; return its start time (s since start)."""
        ...

    def stats(self) -> dict: ...


@dataclass
class RunInfo:
    """What a run is, for the sinks (a recorder's header, a scene's title)."""

    config: Any  # the run's whole configuration (sessions.config.Config)
    timeline: Timeline
    seed: int
    source: dict
    channels: tuple[str, ...]
    meta: dict = field(default_factory=dict)
    clock: Any = None  # the run's clock (``origin`` once it has started)
    #: ``post(name, data)``: a sink or source reports an event of its own (the platform's
    #: state changed); the loop hands it to every sink at the next tick, with that tick
    post: Any = None


@dataclass
class Outcome:
    """How a run ended: ticks flown, complete or why not, its measures and timing, and what
    its source said of itself at the start (``Source.describe``)."""

    ticks: int
    complete: bool
    reason: str
    metrics: dict[str, float]
    timing: dict[str, Any]
    source: dict = field(default_factory=dict)


class SinkBase:
    """Convenience base: every hook does nothing (and hooks left alone are never called)."""

    def start(self, run: RunInfo) -> None:
        pass

    def before_first_tick(self) -> None:
        """Once every sink has started, just before the clock starts (a motion stream hands
        its start pose's stream over to the ticks here)."""

    def after_last_tick(self) -> None:
        """Once the ticks are over (completed, aborted or failed), before ``stats`` and the
        closes (a motion stream streams its start pose again from here)."""

    def on_event(self, k: int, name: str, data: dict) -> None:
        pass

    def on_frame(self, k: int, frame: np.ndarray) -> None:
        pass

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        pass

    def stats(self) -> dict:
        return {}

    def close(self, outcome: Outcome) -> None:
        pass
