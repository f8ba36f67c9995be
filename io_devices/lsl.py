"""Lab Streaming Layer: lrsim as one more LSL source beside EMG, EEG or eye tracking, so a lab
records it with LabRecorder into the same XDF file as everything else.

Two streams, made once (``LslStreams``) and kept for a whole session:

- ``lrsim`` (type ``Control``, double64, nominal rate = the tick rate): one sample per tick
  holding every frame channel (``plant.channels``), labelled with its unit in the stream's
  description (``channels/channel/label``, ``unit``);
- ``lrsim-markers`` (type ``Markers``, string): ``run_start`` (with subject, session and run
  when a session flies it), the run file's own events under their own names
  (``measurement_start``, ``countdown_start``, ``onset``, ``reposition_end``, ``abort``,
  ``late_tick``) and ``run_end`` with the outcome; a marker with data is ``name {json}``.

Timestamps are the tick's own start time on the LSL clock, never the moment of the push: the
run's clock says where its ``wall`` channel starts on ``time.perf_counter`` (``origin``),
and the sink measures the offset of ``pylsl.local_clock`` from ``perf_counter`` once per
run (both are CLOCK_MONOTONIC on Linux: the offset is about zero, but it is measured, not
assumed). So sample k is stamped ``origin + wall_k / speed + offset``, one constant per
run, which the run file keeps in its footer (``timing.lsl_offset_s``, and
``timing.lsl_offset_end_s`` measured again at the end) and which ``run_start`` carries too,
so a run file and an XDF recording align afterwards. Pushing never blocks: LSL buffers in
the outlet, and the push is one C call on the loop's own frame buffer.
"""

from __future__ import annotations

import ctypes
import json
import time
from typing import Any

import numpy as np

from plant import channels as ch
from plant.errors import UsageError
from plant.protocols import Outcome, RunInfo, SinkBase

DATA_NAME, DATA_TYPE = "lrsim", "Control"
MARKER_NAME, MARKER_TYPE = "lrsim-markers", "Markers"


def _quiet_liblsl() -> None:
    """liblsl logs INFO lines to stderr when an outlet opens; unless the lab has its own LSL
    configuration (LSLAPICFG, ./lsl_api.cfg, ~/lsl_api/lsl_api.cfg, /etc/lsl_api/lsl_api.cfg,
    which then stays in force), give it one that logs errors only."""
    import os
    from pathlib import Path

    if "LSLAPICFG" in os.environ or any(p.is_file() for p in (
            Path("lsl_api.cfg"), Path.home() / "lsl_api" / "lsl_api.cfg",
            Path("/etc/lsl_api/lsl_api.cfg"))):
        return
    try:
        cache = Path(os.environ.get("LRSIM_CACHE_DIR") or Path.home() / ".cache" / "lrsim")
        cache.mkdir(parents=True, exist_ok=True)
        cfg = cache / "lsl_api.cfg"
        if not cfg.is_file():
            cfg.write_text("[log]\nlevel = -2\n", encoding="utf-8")
        os.environ["LSLAPICFG"] = str(cfg)
    except OSError:
        pass  # only the log's verbosity is at stake


def import_pylsl():
    """pylsl, or one line saying how to get it (an optional extra)."""
    _quiet_liblsl()
    try:
        import pylsl
    except ImportError:
        raise UsageError(
            "--lsl: pylsl is not installed; pip install 'lrsim[lsl]' (pylsl brings liblsl)"
        ) from None
    return pylsl


def lsl_offset(pylsl) -> float:
    """``local_clock() - perf_counter()``, from the tightest of a few readings."""
    best = (np.inf, 0.0)
    for _ in range(5):
        a = time.perf_counter()
        lsl = pylsl.local_clock()
        b = time.perf_counter()
        best = min(best, (b - a, lsl - 0.5 * (a + b)))
    return best[1]


class LslStreams:
    """The two outlets, made once for a single run or a whole session."""

    def __init__(self, rate_hz: float, source_id: str = "lrsim") -> None:
        pylsl = import_pylsl()
        self.pylsl = pylsl
        info = pylsl.StreamInfo(DATA_NAME, DATA_TYPE, ch.N_CHANNELS, rate_hz,
                                pylsl.cf_double64, f"{source_id}-data")
        chans = info.desc().append_child("channels")
        for name in ch.NAMES:
            c = chans.append_child("channel")
            c.append_child_value("label", name)
            c.append_child_value("unit", ch.UNITS.get(name, ""))
        info.desc().append_child_value("manufacturer", "lrsim")
        self.data = pylsl.StreamOutlet(info)
        minfo = pylsl.StreamInfo(MARKER_NAME, MARKER_TYPE, 1, pylsl.IRREGULAR_RATE,
                                 pylsl.cf_string, f"{source_id}-markers")
        self.markers = pylsl.StreamOutlet(minfo)
        # the data push as one C call on a float64 buffer (pylsl's push_sample builds a
        # ctypes array per call: twice the cost)
        self._push = self.data.do_push_sample
        self._obj = self.data.obj
        self._dbl = ctypes.POINTER(ctypes.c_double)

    def push_frame(self, frame: np.ndarray, stamp: float) -> None:
        self._push(self._obj, frame.ctypes.data_as(self._dbl), ctypes.c_double(stamp),
                   ctypes.c_int(1))

    def push_marker(self, text: str, stamp: float) -> None:
        self.markers.push_sample([text], stamp)

    def consumers(self) -> bool:
        """Both streams have at least one consumer (LabRecorder or any inlet)."""
        return bool(self.data.have_consumers() and self.markers.have_consumers())

    def wait_for_consumers(self, timeout_s: float) -> bool:
        """Wait (never during a run) until both streams are consumed, or ``timeout_s``."""
        end = time.monotonic() + max(0.0, timeout_s)
        while not self.consumers():
            if time.monotonic() >= end:
                return False
            time.sleep(0.01)
        return True

    def close(self) -> None:
        self.data = self.markers = None  # the outlets go with their last reference


def marker_text(name: str, data: dict | None = None) -> str:
    return name if not data else f"{name} {json.dumps(data, separators=(',', ':'), default=str)}"


class LslSink(SinkBase):
    """Streams one run's frames and markers through ``streams`` (see the module)."""

    def __init__(self, streams: LslStreams) -> None:
        self.streams = streams
        self.pushed = 0
        self._pending: list[tuple[int, str]] = []
        self.offset: float | None = None
        self.offset_end: float | None = None

    def start(self, run: RunInfo) -> None:
        self.run = run
        self.clock = run.clock
        self.dt = run.timeline.dt
        self.pushed = 0
        self._pending = []
        self._meta = {k: run.meta[k] for k in ("subject", "session", "run", "kind",
                                               "condition") if k in run.meta}
        self.offset = lsl_offset(self.streams.pylsl)

    def _stamp(self, wall: float) -> float:
        c = self.clock
        return c.origin + wall / c.speed + self.offset

    def on_event(self, k: int, name: str, data: dict) -> None:
        self._pending.append((k, marker_text(name, data)))

    def on_frame(self, k: int, frame: np.ndarray) -> None:
        stamp = self._stamp(frame[ch.WALL])
        if k == 0:  # the clock has started: the mapping of this run is known
            self.streams.push_marker(marker_text("run_start", {
                **self._meta, "input": self.run.source.get("input"), "seed": self.run.seed,
                "lsl_wall_origin_s": self.clock.origin + self.offset,
                "speed": self.clock.speed}), stamp)
        if self._pending:
            for _, text in self._pending:
                self.streams.push_marker(text, stamp)
            self._pending = []
        self.streams.push_frame(frame, stamp)
        self.pushed += 1
        self._last_stamp = stamp

    def stats(self) -> dict:
        self.offset_end = lsl_offset(self.streams.pylsl)
        c = self.clock
        base = (c.origin + self.offset) if c is not None and self.offset is not None else None
        return {
            "lsl_samples": self.pushed,
            # LSL time of a tick = lsl_wall_origin_s + wall / speed
            "lsl_wall_origin_s": base,
            "lsl_offset_s": self.offset,
            "lsl_offset_end_s": self.offset_end,
        }

    def close(self, outcome: Outcome | None) -> None:
        stamp = getattr(self, "_last_stamp", None)
        if outcome is None or self.offset is None:
            return
        for _, text in self._pending:  # an abort after the last frame
            self.streams.push_marker(text, stamp or self.streams.pylsl.local_clock())
        self._pending = []
        end: dict[str, Any] = {"complete": outcome.complete, "reason": outcome.reason,
                               "ticks": outcome.ticks}
        self.streams.push_marker(marker_text("run_end", end),
                                 stamp + self.dt if stamp is not None
                                 else self.streams.pylsl.local_clock())
