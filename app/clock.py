"""Clocks for the loop. ``SimClock`` runs as fast as it can (headless runs, sweeps, replay
verification); the lab's wall clock lives beside it with the same two methods."""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable

import numpy as np


class SimClock:
    """Simulated time: no waiting. ``wait`` returns the real monotonic time since start, so
    a headless run's ``wall`` channel shows how fast it went."""

    realtime = False
    speed = 1.0

    def __init__(self, rate_hz: float = 100.0) -> None:
        self.dt = 1.0 / rate_hz
        self._t0 = 0.0
        self.late_ticks = 0

    def start(self) -> None:
        self._t0 = time.perf_counter()

    @property
    def origin(self) -> float:
        """``time.perf_counter`` at wall time 0 (maps the ``wall`` channel to other clocks)."""
        return self._t0

    def wait(self, k: int) -> float:
        return time.perf_counter() - self._t0

    def stats(self) -> dict:
        return {"clock": "simulated", "late_ticks": 0}


def absolute_sleep() -> Callable[[float], None] | None:
    """``sleep_until(t)``: sleep until ``time.perf_counter()`` reaches t, with
    ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` (perf_counter is CLOCK_MONOTONIC on
    Linux); it releases the interpreter while it sleeps. None where that is not so."""
    if not sys.platform.startswith("linux"):
        return None
    if time.get_clock_info("perf_counter").implementation != "clock_gettime(CLOCK_MONOTONIC)":
        return None
    try:
        import ctypes

        class Timespec(ctypes.Structure):
            _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]

        fn = ctypes.CDLL(None, use_errno=True).clock_nanosleep
        fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(Timespec), ctypes.c_void_p]
        fn.restype = ctypes.c_int
    except (OSError, AttributeError):
        return None
    clock_monotonic, timer_abstime = 1, 1
    ts = Timespec()
    ref = ctypes.byref(ts)

    def sleep_until(t: float) -> None:
        ns = int(t * 1e9)
        ts.tv_sec, ts.tv_nsec = divmod(ns, 1_000_000_000)
        fn(clock_monotonic, timer_abstime, ref, None)  # EINTR: the caller spins the rest

    return sleep_until


def lower_timer_slack() -> bool:
    """Ask Linux for 1 ns timer slack so ``sleep`` wakes close to its deadline (the default
    50 us slack is added to every wake-up). Elsewhere, or if refused, nothing changes."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_timerslack = 29
        return libc.prctl(pr_set_timerslack, ctypes.c_ulong(1), 0, 0, 0) == 0
    except Exception:  # noqa: BLE001 - a missing libc symbol only costs precision
        return False


def raise_priority(priority: int) -> tuple | None:
    """Run this thread under SCHED_FIFO at ``priority`` (Linux; needs CAP_SYS_NICE or an
    rtprio limit). On a busy machine a normal process can wake several ms late; a real-time
    one preempts the others at its deadline. Returns what to restore, or None if refused."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return None
    try:
        old = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return old
    except (OSError, AttributeError):
        return None


def restore_priority(old: tuple | None) -> None:
    if old is not None:
        try:
            os.sched_setscheduler(0, old[0], old[1])
        except OSError:
            pass


#: What was refused already in this process: the warning is one line, once (a session of
#: twenty runs says it at its first run, and every run's record still says what it got).
_WARNED: set[str] = set()


def warn_once(key: str, line: str) -> None:
    if key not in _WARNED:
        _WARNED.add(key)
        print(f"lrsim: warning: {line}", file=sys.stderr, flush=True)


def lock_memory() -> str:
    """``mlockall(MCL_CURRENT | MCL_FUTURE)`` (Linux): the process's pages stay in RAM, so
    no tick waits for a page to come back from disk (the interpreter's and the libraries'
    code included; about 0.1 s and a few hundred MB of resident memory). Returns "locked",
    or "refused (reason)". Without the privilege (root, CAP_IPC_LOCK) it is granted only
    where RLIMIT_MEMLOCK is unlimited: a locked process under a finite limit would fail its
    next allocations instead of paging."""
    if not sys.platform.startswith("linux"):
        return "refused (not Linux)"
    try:
        import ctypes
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
        if os.geteuid() != 0 and soft != resource.RLIM_INFINITY:
            return f"refused (RLIMIT_MEMLOCK {soft // 1024} KiB, not unlimited)"
        libc = ctypes.CDLL(None, use_errno=True)
        mcl_current, mcl_future = 1, 2
        if libc.mlockall(mcl_current | mcl_future) != 0:
            return f"refused ({os.strerror(ctypes.get_errno())})"
        return "locked"
    except Exception as exc:  # noqa: BLE001 - a missing libc symbol: say so, run on
        return f"refused ({type(exc).__name__}: {exc})"


def unlock_memory() -> None:
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).munlockall()
    except Exception:  # noqa: BLE001 - nothing was locked then
        pass


class RealTime:
    """What a real-time run asks of the OS for its duration, and what it got: SCHED_FIFO at
    ``priority`` for the calling thread (the tick's, never the display's: a FIFO loop
    starves the X server its own flip waits on), the process's memory locked, and the
    garbage collector frozen and disabled (a full collection of the interpreter's objects
    takes a quarter of a second here, at a moment nobody chooses). ``release`` gives
    everything back. A refusal is one warning line (once per process) and is in
    ``record()``; priority 0 asks for none of it except the collector."""

    def __init__(self, priority: int) -> None:
        self.priority = int(priority)
        self._old_sched: tuple | None = None
        self._locked = False
        self._gc_was_enabled: bool | None = None
        self.got: dict = {"priority": "normal", "memory_lock": "not asked", "gc": "running"}

    def acquire(self) -> dict:
        import gc

        if self.priority > 0:
            refused = []
            self._old_sched = raise_priority(self.priority)
            if self._old_sched is not None:
                self.got["priority"] = f"SCHED_FIFO {self.priority}"
            else:
                self.got["priority"] = "normal (real-time priority refused)"
                refused.append(f"SCHED_FIFO {self.priority} refused, the loop runs at normal "
                               "priority (root, CAP_SYS_NICE or an rtprio limit grants it)")
            mem = lock_memory()
            self._locked = mem == "locked"
            self.got["memory_lock"] = mem
            if not self._locked:
                refused.append(f"memory lock {mem}")
            if refused:  # one line, once: every run's record says what it got
                warn_once("realtime", "; ".join(refused) + ": timing may suffer (`lrsim "
                          "preflight`; --rt-priority 0 asks for none of it)")
        # no collection first: a full one takes a quarter of a second here, holding the
        # interpreter (the motion stream's start pose would pause); freezing is O(1)
        self._gc_was_enabled = gc.isenabled()
        gc.disable()
        gc.freeze()
        self.got["gc"] = "frozen and disabled"
        return dict(self.got)

    @property
    def fifo(self) -> bool:
        return self._old_sched is not None

    def release(self) -> None:
        import gc

        restore_priority(self._old_sched)
        self._old_sched = None
        if self._locked:
            unlock_memory()
            self._locked = False
        if self._gc_was_enabled is not None:
            gc.unfreeze()
            if self._gc_was_enabled:
                gc.enable()
            self._gc_was_enabled = None

    def record(self) -> dict:
        return dict(self.got)


def tick_stats(
    starts: np.ndarray,
    dt: float,
    cpu_s: float,
    elapsed_s: float,
    *,
    late_threshold_s: float = 0.002,
) -> dict:
    """Timing figures of a run from its tick start times (s since start, tick k due at k*dt):
    the numbers the lab quotes (mean period, p50/p99 |period - dt|, lateness, CPU)."""
    n = int(starts.size)
    out: dict = {
        "ticks_timed": n,
        "cpu_percent": 100.0 * cpu_s / elapsed_s if elapsed_s > 0 else float("nan"),
    }
    if n >= 2:
        periods = np.diff(starts)
        err = np.abs(periods - dt)
        out["mean_period_ms"] = 1e3 * (starts[-1] - starts[0]) / (n - 1)
        out["period_err_p50_ms"] = 1e3 * float(np.percentile(err, 50))
        out["period_err_p99_ms"] = 1e3 * float(np.percentile(err, 99))
        out["period_err_max_ms"] = 1e3 * float(err.max())
    if n >= 1:
        lateness = starts - dt * np.arange(n)
        out["lateness_max_ms"] = 1e3 * float(lateness.max())
        out["late_count"] = int(np.count_nonzero(lateness > late_threshold_s))
        out["late_threshold_ms"] = 1e3 * late_threshold_s
    return out


class TickRecorder:
    """Keeps every tick's start time in a preallocated array that doubles when full."""

    def __init__(self, capacity: int = 6000) -> None:
        self._starts = np.zeros(max(16, capacity))
        self._n = 0
        self._cpu0 = 0.0
        self._cpu1: float | None = None
        self._elapsed: float | None = None

    def _record(self, t: float) -> None:
        if self._n == self._starts.size:
            self._starts = np.concatenate([self._starts, np.zeros(self._starts.size)])
        self._starts[self._n] = t
        self._n += 1

    def tick_times(self) -> np.ndarray:
        """Start time of every tick so far (s since start; the ``wall`` channel)."""
        return self._starts[: self._n].copy()


class WallClock(TickRecorder):
    """The lab's clock: tick k starts at start + k*dt on ``time.perf_counter`` (monotonic).

    It sleeps until ``spin_s`` before the deadline and spins the rest, because a sleep alone
    wakes up to a millisecond late. Deadlines are absolute, so nothing drifts; a late tick
    starts late (the loop counts it and sends a ``late_tick`` event) but the next deadline
    stays on the grid. After a stall longer than a tick the overdue ticks run at once, each
    one counted late, until the grid is reached: simulated time is never skipped or
    stretched, and no lateness goes unrecorded. ``realtime_priority`` > 0 asks for
    SCHED_FIFO for the thread that starts the clock, and locked memory, for the run
    (``RealTime``: restored afterwards), which keeps wake-ups on time on a busy machine; the
    garbage collector is frozen for the run in any case. ``speed`` plays the grid that
    many times faster than real time (a replay at ``--speed X``): tick k is due at
    start + k*dt/speed, and every time the clock hands out or keeps is in run seconds (wall
    seconds times speed), so lateness, periods and the ``wall`` channel stay comparable
    with a run at real time.
    """

    realtime = True
    #: Spin this long before a deadline at normal priority: with the timer slack lowered,
    #: wake-ups here are mostly within 0.1-0.2 ms (worst seen 0.66 ms late over 2000 ticks,
    #: still far below the 2 ms late threshold); 1 ms of spin cost 10 % of a core for nothing.
    SPIN_S = 0.0005
    #: Under SCHED_FIFO no spin: the thread sleeps until the deadline itself
    #: (``clock_nanosleep`` with an absolute time, which releases the interpreter) and the
    #: kernel wakes it there within some microseconds. A spin would hold the interpreter
    #: the display's thread shares, which may then force this thread to hand it over and
    #: wait for a thread of normal priority to take it.
    SPIN_FIFO_S = 0.0

    def __init__(
        self,
        rate_hz: float = 100.0,
        *,
        spin_s: float | None = None,
        capacity: int = 6000,
        late_threshold_s: float = 0.002,
        realtime_priority: int = 0,
        speed: float = 1.0,
    ) -> None:
        if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed {speed!r}: must be a finite number > 0")
        super().__init__(capacity)
        self.speed = float(speed)
        self.spin_arg = spin_s
        self.spin_s = self.SPIN_S if spin_s is None else spin_s
        self.realtime_priority = realtime_priority
        self._rt: RealTime | None = None
        self._sleep_until: Callable[[float], None] | None = None
        self.priority = "normal"
        self.memory_lock = "not asked"
        self.gc_state = "running"
        self.dt = 1.0 / rate_hz
        self.late_threshold_s = late_threshold_s
        self.timer_slack_lowered = False
        self._t0 = 0.0

    def prepare(self) -> None:
        """What the run asks of the OS (``RealTime``), on the thread that will tick: the
        loop calls it before the sinks start, because locking the memory and a full
        collection take up to a tenth of a second (the motion stream's start pose must not
        pause that long before tick 0)."""
        if self._rt is not None:
            return
        self.timer_slack_lowered = lower_timer_slack()
        self._rt = RealTime(self.realtime_priority)
        got = self._rt.acquire()
        self.priority = got["priority"]
        self.memory_lock = got["memory_lock"]
        self.gc_state = got["gc"]
        if self._rt.fifo and self.spin_arg is None:
            self.spin_s = self.SPIN_FIFO_S
            self._sleep_until = absolute_sleep()

    def start(self) -> None:
        self.prepare()
        self._n = 0
        self._cpu1 = self._elapsed = None
        self._cpu0 = time.process_time()
        self._t0 = time.perf_counter()

    @property
    def origin(self) -> float:
        """``time.perf_counter`` at wall time 0: tick k's wall w was perf_counter
        origin + w / speed (maps the ``wall`` channel to other clocks, e.g. LSL's)."""
        return self._t0

    def wait(self, k: int) -> float:
        deadline = self._t0 + k * self.dt / self.speed
        clock = time.perf_counter
        if self._sleep_until is not None:  # SCHED_FIFO: the kernel wakes us at the deadline
            self._sleep_until(deadline)
        else:
            left = deadline - clock()
            if left > self.spin_s:
                time.sleep(left - self.spin_s)
        now = clock()
        while now < deadline:
            now = clock()
        t = (now - self._t0) * self.speed
        self._record(t)
        return t

    def stop(self) -> None:
        """Freeze CPU and elapsed time (``stats`` calls it if nobody did)."""
        if self._cpu1 is None:
            self._cpu1 = time.process_time()
            self._elapsed = time.perf_counter() - self._t0
            if self._rt is not None:
                self._rt.release()
                self._rt = None

    def stats(self) -> dict:
        self.stop()
        st = tick_stats(
            self._starts[: self._n],
            self.dt,
            self._cpu1 - self._cpu0,
            self._elapsed or 0.0,
            late_threshold_s=self.late_threshold_s,
        )
        return {
            "clock": "wall",
            "speed": self.speed,
            "spin_ms": 1e3 * self.spin_s,
            "timer_slack_lowered": self.timer_slack_lowered,
            "priority": self.priority,
            "memory_lock": self.memory_lock,
            "gc": self.gc_state,
            **st,
        }


def timing_line(timing: dict) -> str:
    """One human line of a run's tick timing (the figures the lab quotes)."""
    if timing.get("clock") != "wall" or "mean_period_ms" not in timing:
        return f"clock {timing.get('clock', '?')}"
    speed = timing.get("speed", 1.0)
    s = (
        ("wall clock" if speed == 1.0 else f"wall clock x{speed:g} (run seconds)")
        + f": mean period {timing['mean_period_ms']:.4f} ms, |period-dt| "
        f"p50 {timing['period_err_p50_ms']:.3f} ms p99 {timing['period_err_p99_ms']:.3f} ms "
        f"max {timing['period_err_max_ms']:.2f} ms, late ticks {timing.get('late_ticks', 0)}, "
        f"max lateness {timing['lateness_max_ms']:.2f} ms, CPU {timing['cpu_percent']:.1f} %"
    )
    if "frames_presented" in timing:
        s += (
            f"; {timing['frames_presented']} frames presented "
            f"({timing['frames_presented_per_s']:.1f}/s), frame age p50 "
            f"{timing['frame_age_p50_ms']:.2f} p99 {timing['frame_age_p99_ms']:.2f} ms, "
            f"render p50 {timing['render_p50_ms']:.2f} p99 {timing['render_p99_ms']:.2f} "
            f"max {timing['render_max_ms']:.2f} ms"
        )
    if timing.get("priority") and timing["priority"] != "normal":
        s += f"; {timing['priority']}, memory {timing.get('memory_lock', '?')}"
    return s
