"""The wall clock: deadlines on the grid, never early, a stall is late but skips nothing.
No assertion here depends on how fast the machine is."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app.clock import TickRecorder, WallClock, tick_stats, timing_line
from app.loop import SinkBase, run
from pilot_models.model_pilot import ModelPilot
from plant import channels as ch


def test_tick_stats_closed_form():
    dt = 0.01
    starts = dt * np.arange(101)
    starts[50] += 0.003  # one tick 3 ms late: periods 13 ms and 7 ms around it
    st = tick_stats(starts, dt, cpu_s=0.25, elapsed_s=1.0)
    assert st["mean_period_ms"] == pytest.approx(10.0)
    assert st["period_err_max_ms"] == pytest.approx(3.0)
    assert st["period_err_p50_ms"] == pytest.approx(0.0, abs=1e-9)
    assert st["lateness_max_ms"] == pytest.approx(3.0)
    assert st["late_count"] == 1 and st["ticks_timed"] == 101
    assert st["cpu_percent"] == pytest.approx(25.0)
    assert "mean period 10.0000 ms" in timing_line({"clock": "wall", **st, "late_ticks": 1})


def test_recorder_grows():
    r = TickRecorder(capacity=16)
    for i in range(100):
        r._record(float(i))
    assert np.array_equal(r.tick_times(), np.arange(100.0))


class Stall(SinkBase):
    """Blocks 45 ms at tick 3, like a hiccup of the machine."""

    def __init__(self) -> None:
        self.events: list[tuple[int, str]] = []
        self.t: list[float] = []

    def on_event(self, k, name, data):
        self.events.append((k, name))

    def on_frame(self, k, frame):
        self.t.append(float(frame[ch.T]))
        if k == 3:
            time.sleep(0.045)


def test_never_early_and_a_stall_skips_no_sim_time(cfg):
    clock = WallClock(cfg.timing.rate_hz, capacity=8)  # grows past 8
    stall = Stall()
    out = run(cfg, clock, ModelPilot(cfg), [stall], duration_s=0.3)
    starts = clock.tick_times()
    k = np.arange(starts.size)
    assert out.complete and starts.size == 30
    assert np.all(starts >= k * 0.01 - 1e-9)  # never before its deadline (up to rounding)
    assert np.all(np.diff(starts) > 0)
    assert stall.t == pytest.approx(list(k * 0.01))  # simulated time stays on the grid
    late = [kk for kk, name in stall.events if name == "late_tick"]
    assert 4 in late  # tick 4 was due at 40 ms but tick 3 ran until >= 75 ms
    assert out.timing["late_ticks"] >= 1 and out.timing["clock"] == "wall"
    assert out.timing["ticks_timed"] == 30 and out.timing["lateness_max_ms"] >= 35.0


#: Makes this process unable to get SCHED_FIFO, as an unprivileged user is: back to
#: SCHED_OTHER (a real-time policy leaked from the parent would be kept), RLIMIT_RTPRIO 0 and
#: CAP_SYS_NICE dropped from its capability sets (capset(2), version 3; lowering all three
#: is always allowed, and the uid stays, so the project's files stay readable).
DROP_RT = """
import ctypes, os, resource
os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
class _Hdr(ctypes.Structure):
    _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]
class _Data(ctypes.Structure):
    _fields_ = [("effective", ctypes.c_uint32), ("permitted", ctypes.c_uint32),
                ("inheritable", ctypes.c_uint32)]
_libc = ctypes.CDLL(None, use_errno=True)
_hdr, _data = _Hdr(0x20080522, 0), (_Data * 2)()
assert _libc.capget(ctypes.byref(_hdr), _data) == 0, ctypes.get_errno()
for _f in ("effective", "permitted", "inheritable"):
    setattr(_data[0], _f, getattr(_data[0], _f) & ~(1 << 23))  # CAP_SYS_NICE
assert _libc.capset(ctypes.byref(_hdr), _data) == 0, ctypes.get_errno()
"""

#: Asks the kernel for SCHED_FIFO 5 the way ``raise_priority`` does; prints 1 or 0.
PROBE_RT = """
import os
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(5))
    print(int((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
              == (os.SCHED_FIFO, 5)))
except PermissionError:
    print(0)
"""

#: A 0.1 s loop asking for priority 5, logging the scheduler of every tick; prints JSON.
RUN_RT = """
import json, os
from app.clock import WallClock
from app.config import load_config
from app.loop import SinkBase, run
from pilot_models.model_pilot import ModelPilot
class Log(SinkBase):
    seen = set()
    def on_frame(self, k, frame):
        self.seen.add((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))
cfg = load_config()
out = run(cfg, WallClock(cfg.timing.rate_hz, realtime_priority=5), ModelPilot(cfg), [Log()],
          duration_s=0.1)
print(json.dumps({"complete": out.complete, "priority": out.timing["priority"],
                  "spin_ms": out.timing["spin_ms"], "seen": sorted(Log.seen),
                  "after": os.sched_getscheduler(0)}))
"""


def child(code: str) -> str:
    """Run ``code`` in a fresh interpreter that inherits this process's credentials,
    limits and cgroup (what decides SCHED_FIFO); its stdout."""
    root = str(Path(__file__).resolve().parents[2])
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, cwd=root, env=dict(os.environ, PYTHONPATH=root))
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


class SchedLog(SinkBase):
    """The scheduling policy and priority the loop's thread ran under, at every tick."""

    def __init__(self) -> None:
        self.seen: set[tuple[int, int]] = set()

    def on_frame(self, k, frame):
        self.seen.add((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))


needs_sched = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"),
                                 reason="no sched_setscheduler (not Linux)")


@needs_sched
def test_realtime_priority_is_what_the_kernel_grants_and_is_restored(cfg):
    """A child process (same uid, capabilities, RLIMIT_RTPRIO, cgroup) asks for SCHED_FIFO 5
    first: if it got it, the loop must run every tick under SCHED_FIFO 5 and say so (and
    spin the shorter FIFO time); if refused, it must say "refused" and run as before."""
    granted = child(PROBE_RT) == "1"
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    log = SchedLog()
    clock = WallClock(cfg.timing.rate_hz, realtime_priority=5)
    out = run(cfg, clock, ModelPilot(cfg), [log], duration_s=0.1)
    assert out.complete
    if granted:
        assert out.timing["priority"] == "SCHED_FIFO 5"
        assert out.timing["spin_ms"] == pytest.approx(1e3 * WallClock.SPIN_FIFO_S)
        assert log.seen == {(os.SCHED_FIFO, 5)}
    else:
        assert out.timing["priority"] == "normal (real-time priority refused)"
        assert out.timing["spin_ms"] == pytest.approx(1e3 * WallClock.SPIN_S)
        assert log.seen == {before}
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


@needs_sched
def test_refused_realtime_priority_falls_back_to_normal():
    """Where SCHED_FIFO is surely refused (no CAP_SYS_NICE, RLIMIT_RTPRIO 0: any
    unprivileged lab account), the run goes on at normal priority and says it was refused,
    whatever this machine would grant."""
    assert child(DROP_RT + PROBE_RT) == "0"  # the kernel refuses it there
    res = json.loads(child(DROP_RT + RUN_RT).splitlines()[-1])
    assert res["complete"] and res["priority"] == "normal (real-time priority refused)"
    assert res["spin_ms"] == pytest.approx(1e3 * WallClock.SPIN_S)
    assert res["seen"] == [[os.SCHED_OTHER, 0]] and res["after"] == os.SCHED_OTHER
