"""Conformance checks of the run protocols, for anyone who adds a source or a sink (like
Gymnasium's env checker): ``check_source(source, cfg)`` and ``check_sink(sink, cfg)`` drive
the object through the calls the loop makes, in the loop's order, and raise
``ConformanceError`` naming the method and what it did wrong. The tests run them over every
registered source and every sink the run builder makes."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from plant import channels as ch
from plant.helicopter import Plant
from plant.measures import block_ticks
from plant.protocols import Outcome, RunInfo
from plant.timeline import Timeline


class ConformanceError(AssertionError):
    """An object that does not keep the protocol it claims."""


def _need(ok: bool, what: str) -> None:
    if not ok:
        raise ConformanceError(what)


def check_source(source: Any, cfg: Any, *, reads: int = 5) -> None:
    """The Source protocol: ``kind`` (text), ``channels`` (a tuple of frame channels it
    fills), ``reset(seed)``, ``read(frame)`` -> a finite deflection in rad (within the
    stick's travel unless the source says ``within_travel = False``: a model pilot's wanted
    deflection may pass the stop, and the plant clamps it), the same readings after the same
    reset (a source is a function of its seed and the frames), ``describe()`` -> a dict whose
    ``input`` is the kind, ``close()``."""
    kind = getattr(source, "kind", None)
    _need(isinstance(kind, str) and bool(kind), f"kind: {kind!r} is not a name")
    chans = getattr(source, "channels", None)
    _need(isinstance(chans, tuple) and all(isinstance(c, str) for c in chans),
          f"channels: {chans!r} is not a tuple of channel names")
    unknown = [c for c in chans if c not in ch.INDEX]
    _need(not unknown, f"channels: {unknown} are not frame channels (plant.channels)")
    for hook in ("reset", "read", "describe", "close"):
        _need(callable(getattr(source, hook, None)), f"{hook}: missing")
    frame = Plant.from_config(cfg).initial_frame()
    limit = cfg.stick.max_deflection_rad + 1e-12
    bounded = getattr(source, "within_travel", True)
    runs = []
    for seed in (0, 1, 0):
        source.reset(seed)
        values = []
        for _ in range(reads):
            v = source.read(frame.copy())
            _need(isinstance(v, float) and math.isfinite(v),
                  f"read: returned {v!r}, not a finite float (rad)")
            _need(not bounded or abs(v) <= limit,
                  f"read: {v!r} rad is past the stick's travel ({limit:.4f} rad)")
            values.append(v)
        runs.append(values)
    _need(runs[0] == runs[2], "read: the same seed gave other readings after reset "
          f"({runs[0]} then {runs[2]})")
    d = source.describe()
    _need(isinstance(d, dict), f"describe: returned {type(d).__name__}, not a dict")
    _need(d.get("input") == kind, f"describe: input {d.get('input')!r} is not the kind {kind!r}")
    source.close()


def check_sink(sink: Any, cfg: Any, *, seconds: float = 1.2) -> None:
    """The Sink protocol, as the loop drives it: ``start(RunInfo)``, ``on_event`` for the
    timeline's events, ``on_frame`` every tick with a reused buffer, ``on_block`` with every
    ``timing.block_s`` of frames (the last one short), then ``stats()`` -> a dict with text
    keys, then ``close(outcome)``. Every hook must exist (``SinkBase`` gives do-nothing
    ones)."""
    for hook in ("start", "on_event", "on_frame", "on_block", "stats", "close"):
        _need(callable(getattr(sink, hook, None)), f"{hook}: missing (derive from SinkBase)")
    timeline = Timeline.from_config(cfg, seconds)
    plant = Plant.from_config(cfg)
    info = RunInfo(cfg, timeline, 0, {"input": "check"}, ch.BASE_CHANNELS, {})
    sink.start(info)
    events = timeline.events()
    b = block_ticks(cfg.timing.block_s, timeline.rate_hz)
    rows = np.zeros((b, ch.N_CHANNELS))
    cur, nxt = plant.initial_frame(), np.zeros(ch.N_CHANNELS)
    from plant.helicopter import tick_rows_impl

    n = timeline.n_ticks
    for k in range(n):
        for name, data in events.get(k, ()):
            sink.on_event(k, name, data)
        tick_rows_impl(k, cur, nxt, 0.0, plant.params, rows)
        sink.on_frame(k, cur)
        cur, nxt = nxt, cur
        if (k + 1) % b == 0:
            sink.on_block(k + 1 - b, rows)
    if n % b:
        sink.on_block(n - n % b, rows[: n % b])
    st = sink.stats()
    _need(isinstance(st, dict) and all(isinstance(k, str) for k in st),
          f"stats: returned {st!r}, not a dict with text keys")
    sink.close(Outcome(n, True, "completed", {}, dict(st)))
