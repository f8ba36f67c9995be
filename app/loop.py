"""The one loop of every mode: lab run, headless model pilot, replay.

Per tick k:  wall = clock.wait(k);  stick = source.read(frame_k);  plant.tick(k, ...);
then the sinks see frame k (state at t_k, stick and u at t_k). The clock, the source and
the sinks are what differ between modes; the loop does not know which it has.

Sinks listen in one of two ways, or both: ``on_frame`` every tick (the motion stream, the
scene: they need the newest frame at once) and ``on_block`` with every ``timing.block_s`` of
frames as one array (the recorder, the score keeper: bulk work, nothing per tick). The
compiled tick writes each finished frame into that block itself, so a bulk listener costs no
Python per tick. Only the hooks a sink overrides are called.

Per-tick Python is kept thin (one clock call, one source call, one compiled plant call, the
per-tick sinks): a 60 s run takes a few milliseconds here (``lrsim bench core``).
"""

from __future__ import annotations

import signal
import threading
import time
from typing import Any

import numpy as np

from plant import channels as ch
from plant.helicopter import Plant, tick_rows_impl
from plant.measures import WindowMeasures, block_ticks
from plant.protocols import (  # noqa: F401 - the protocols, re-exported for the app
    Clock,
    Outcome,
    RunAborted,
    RunInfo,
    Sink,
    SinkBase,
    Source,
)
from plant.timeline import Timeline


class ScoreKeeper(SinkBase):
    """RMS(e_y) and max|e_y| over the measurement window (SPEC §8), from the frame blocks."""

    def __init__(self) -> None:
        self.measures = WindowMeasures(0)

    def start(self, run: RunInfo) -> None:
        self.measures = WindowMeasures(run.timeline.measurement_start_tick)

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        self.measures.add(k0, rows[:, ch.E_Y])

    def metrics(self) -> dict[str, float]:
        return self.measures.result()


def warm_up(plant: Plant, source: Source, rows: np.ndarray) -> None:
    """Load every compiled kernel (numba's on-disk cache) before the clock starts, on scratch
    frames, so that tick 0 of a real-time run is not late by a second: the tick, and the
    source's own kernels if it has any (``warm_up``; the loop resets the source afterwards).
    Sinks warm themselves in ``start`` (the display draws its fonts and scene there)."""
    cur = plant.initial_frame()
    tick_rows_impl(0, cur.copy(), np.zeros_like(cur), 0.0, plant.params, rows.copy())
    warm = getattr(source, "warm_up", None)
    if warm is not None:
        warm(cur.copy())


def _overrides(sink: object, hook: str) -> bool:
    """Whether a sink really implements ``hook`` (SinkBase's do-nothing hooks are skipped)."""
    impl = getattr(type(sink), hook, None)
    return impl is not None and impl is not getattr(SinkBase, hook)


def _tell_abort(sinks, k: int, reason: str) -> BaseException | None:
    """The abort event to every sink. A second Ctrl-C or a failing sink here must not skip
    the closes that follow (the recorder's pending blocks and footer); the first such
    exception is returned to be raised after them."""
    err: BaseException | None = None
    for s in sinks:
        try:
            s.on_event(k, "abort", {"reason": reason})
        except BaseException as exc:  # noqa: BLE001
            if err is None:
                err = exc
    return err


def _deliver(listeners: list, k0: int, rows: np.ndarray) -> None:
    """Hand a block to every bulk listener, even when one of them raises (the recorder
    must not lose a block because another sink aborted the run); the first error is
    raised after all have had it."""
    err: BaseException | None = None
    for g in listeners:
        try:
            g(k0, rows)
        except BaseException as exc:
            if err is None:
                err = exc
    if err is not None:
        raise err


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP during a run: handled as Ctrl-C is (every sink closes, the recorder
    writes its footer), with its own reason and exit status 128 + N."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.reason = f"terminated ({signal.Signals(signum).name})"
        self.exit_status = 128 + signum
        super().__init__(self.reason)


class _Endings:
    """SIGTERM and SIGHUP as ``Terminated`` while a run flies (main thread, and only where
    they would kill us: a SIGHUP ignored by nohup stays ignored). The first raises; later
    ones while the sinks close are only remembered, so they never cut the footer short.

    ``polled``: no signal raises where it lands; each is remembered, Ctrl-C (SIGINT, where
    its handler is Python's default) too, and ``raise_caught`` raises it at a point the
    caller chooses. The window's thread polls so: an exception raised inside a
    ``Condition.wait`` can leave its lock released under the ``with`` that then releases it
    again ("cannot release un-acquired lock", a traceback instead of the footer's reason)."""

    def __init__(self, polled: bool = False) -> None:
        self.caught: int | None = None
        self.armed = not polled
        self._old: dict[int, Any] = {}
        if threading.current_thread() is not threading.main_thread():
            return
        names = ("SIGTERM", "SIGHUP") + (("SIGINT",) if polled else ())
        for name in names:
            sig = getattr(signal, name, None)
            # taken over: the default (it kills) and a C library's own handler (None: SDL's
            # turns SIGTERM into a window QUIT, "stopped by operator"); left alone: SIG_IGN
            # (nohup) and a Python handler of the program's (but Python's own Ctrl-C)
            ours = (signal.SIG_DFL, None) + ((signal.default_int_handler,) if polled else ())
            if sig is None or signal.getsignal(sig) not in ours:
                continue
            try:
                self._old[sig] = signal.signal(sig, self._on_signal)
            except (ValueError, OSError):  # pragma: no cover - not allowed here
                pass

    def _on_signal(self, signum: int, frame: object) -> None:
        if self.caught is None:
            self.caught = signum
        if self.armed:
            self.armed = False
            raise Terminated(signum)

    def raise_caught(self) -> None:
        """Raise what was caught, if anything: ``KeyboardInterrupt`` for Ctrl-C, else
        ``Terminated``."""
        if self.caught == signal.SIGINT:
            raise KeyboardInterrupt
        if self.caught is not None:
            raise Terminated(self.caught)

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, signal.SIG_DFL if old is None else old)
        self._old.clear()


#: The signal guard for a caller that flies the loop on another thread (the display's
#: ``present_while``): signals reach only the main thread.
Endings = _Endings


#: A run whose |e_y| passes this (8 times the course's 121.92 m: no pilot flies the task so)
#: or whose state is no longer finite has diverged: it ends there as "diverged" instead of
#: flying on to 10^7 m.
DIVERGED_EY_M = 1.0e3


def _check_diverged(rows: np.ndarray, k0: int, dt: float) -> None:
    e = rows[:, ch.E_Y]
    bad = ~(np.abs(e) <= DIVERGED_EY_M)  # NaN counts as diverged
    if bad.any():
        i = int(np.argmax(bad))
        raise RunAborted(f"diverged (|e_y| {abs(e[i]):.3g} m > {DIVERGED_EY_M:g} m at t = "
                         f"{(k0 + i) * dt:.2f} s)")


def run(
    config: Any,
    clock: Clock,
    source: Source,
    sinks: list[Sink],
    *,
    seed: int = 0,
    duration_s: float | None = None,
    meta: dict | None = None,
    plant: Plant | None = None,
    late_threshold_s: float = 0.002,
    judge: Any = None,
) -> Outcome:
    """Fly one run to its end (or abort) and return its outcome; sinks are always closed
    (also on SIGTERM and SIGHUP, which end the run as Ctrl-C does: ``Terminated``).
    ``judge(timing, ticks) -> dict`` adds to the timing record (the verdict) before the
    sinks close, so the recorder's footer holds it."""
    endings = _Endings()
    try:
        return _run(config, clock, source, sinks, endings, seed=seed, duration_s=duration_s,
                    meta=meta, plant=plant, late_threshold_s=late_threshold_s, judge=judge)
    finally:
        endings.restore()


def _run(
    config: Any,
    clock: Clock,
    source: Source,
    sinks: list[Sink],
    endings: _Endings,
    *,
    seed: int = 0,
    duration_s: float | None = None,
    meta: dict | None = None,
    plant: Plant | None = None,
    late_threshold_s: float = 0.002,
    judge: Any = None,
) -> Outcome:
    timeline = Timeline.from_config(config, duration_s)
    plant = plant or Plant.from_config(config)
    score = ScoreKeeper()
    all_sinks: list[Sink] = [score, *sinks]
    b = block_ticks(config.timing.block_s, timeline.rate_hz)
    rows = np.zeros((b, ch.N_CHANNELS))
    warm_up(plant, source, rows)
    source.reset(seed)
    chans = ch.BASE_CHANNELS + tuple(c for c in source.channels if c not in ch.BASE_CHANNELS)
    info = RunInfo(config, timeline, seed, source.describe(), chans, dict(meta or {}), clock)
    posted: list[tuple[str, dict]] = []
    info.post = lambda name, data=None: posted.append((name, dict(data or {})))
    started: list[Sink] = []
    prepare = getattr(clock, "prepare", None)
    try:
        if prepare is not None:  # a real-time run's requests to the OS: slow, so before the
            prepare()  # sinks start (the motion stream's start pose must not pause)
        for s in all_sinks:
            s.start(info)
            started.append(s)
        for s in all_sinks:
            if _overrides(s, "before_first_tick"):
                s.before_first_tick()
    except BaseException as exc:  # a sink that cannot start: close the ones that did
        stop = getattr(clock, "stop", None)
        if stop is not None:  # what the clock asked of the OS is given back
            stop()
        failed = Outcome(0, False, f"error: {type(exc).__name__}: {exc}", score.metrics(), {})
        for s in reversed(started):
            try:
                s.close(failed)
            except Exception:
                pass
        source.close()
        raise

    events = timeline.events()
    n = timeline.n_ticks
    cur = plant.initial_frame()
    nxt = np.zeros_like(cur)
    kernel = tick_rows_impl
    params = plant.params
    read = source.read
    on_frame = [s.on_frame for s in all_sinks if _overrides(s, "on_frame")]
    on_block = [s.on_block for s in all_sinks if _overrides(s, "on_block")]
    # late means late on the wall: the clock speaks run seconds, so scale by its speed
    late_limit = late_threshold_s * clock.speed if clock.realtime else float("inf")
    dt = timeline.dt
    late = 0
    k = 0
    done = 0  # ticks completed (kernel and per-tick sinks)
    delivered = 0  # ticks handed to the bulk listeners
    complete, reason = False, "error"
    pending: BaseException | None = None
    t_begin = time.perf_counter()
    cpu_begin = time.thread_time()
    try:
        clock.start()
        for k in range(n):
            wall = clock.wait(k)
            cur[ch.WALL] = wall
            if wall - k * dt > late_limit:
                late += 1
                for s in all_sinks:
                    s.on_event(k, "late_tick", {"late_s": wall - k * dt})
            ev = events.get(k)
            if ev is not None:
                for name, data in ev:
                    for s in all_sinks:
                        s.on_event(k, name, data)
            if posted:  # events the sinks reported since the last tick
                for name, data in posted:
                    for s in all_sinks:
                        s.on_event(k, name, data)
                posted.clear()
            kernel(k, cur, nxt, read(cur), params, rows)
            for f in on_frame:
                f(k, cur)
            cur, nxt = nxt, cur
            done = k + 1
            if done % b == 0:
                delivered = done
                _deliver(on_block, done - b, rows)
                _check_diverged(rows, done - b, dt)
        if done > delivered:
            _check_diverged(rows[: done - delivered], delivered, dt)
        complete, reason = True, "completed"
    except RunAborted as exc:
        reason = exc.reason
        pending = _tell_abort(all_sinks, done, reason)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP (Terminated)
        endings.armed = False
        reason = getattr(exc, "reason", "interrupted")
        pending = exc
        _tell_abort(all_sinks, done, reason)
    except BaseException as exc:  # a crash still closes every sink (the recorder's footer)
        reason = f"error: {type(exc).__name__}: {exc}"
        pending = exc
    endings.armed = False  # from here on a SIGTERM is remembered, never raised mid-close
    for s in started:  # the ticks are over (the motion stream hands back to its start pose
        if _overrides(s, "after_last_tick"):  # before the slow closes: files, the window)
            try:
                s.after_last_tick()
            except BaseException as exc:  # noqa: BLE001 - the closes below must still happen
                if pending is None:
                    pending = exc
    if done > delivered:  # the last, short block
        try:
            _deliver(on_block, delivered, rows[: done - delivered])
        except BaseException as exc:
            if pending is None:
                pending = exc
    elapsed = time.perf_counter() - t_begin
    loop_cpu = time.thread_time() - cpu_begin
    timing = {**clock.stats(), "late_ticks": late, "elapsed_s": elapsed, "loop_cpu_s": loop_cpu}
    for s in started:
        try:
            timing.update(s.stats())
        except BaseException as exc:  # noqa: BLE001 - the closes below must still happen
            if pending is None:
                pending = exc
    if judge is not None:  # the timing verdict, before the recorder writes its footer
        try:
            timing.update(judge(timing, done))
        except Exception as exc:  # noqa: BLE001 - the closes below must still happen
            if pending is None:
                pending = exc
    outcome = Outcome(done, complete, reason, score.metrics(), timing, dict(info.source))
    try:
        source.close()
    finally:
        for s in reversed(started):
            try:
                s.close(outcome)
            except Exception as exc:  # one failing sink must not keep the others from closing
                if pending is None:
                    pending = exc
    if pending is None and endings.caught is not None:
        pending = Terminated(endings.caught)  # it came while the sinks closed
    if pending is not None:
        raise pending
    return outcome
