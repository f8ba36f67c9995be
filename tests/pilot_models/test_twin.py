"""One fit on two cores (pilot_models.twin): a forked twin of the fitting process takes
every other independent job. The fit it gives is the serial fit, bit for bit; the twin is
a real process that is gone after the fit; a twin that dies or fails leaves the parent to
do its share, raising what the serial loop raises."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pilot_models import fit as F
from pilot_models import twin as tw

pytestmark = pytest.mark.skipif(not tw.available(), reason="needs Linux and two cores")


def _children() -> set[int]:
    me = os.getpid()
    with open(f"/proc/{me}/task/{me}/children", encoding="ascii") as fh:
        return {int(p) for p in fh.read().split()}


def test_a_fit_on_two_cores_is_the_serial_fit_bit_for_bit(cfg):
    """Pooled FB runs with remnant: every estimate, standard error, the criterion, the
    evaluation counts and the delay profile equal the serial fit's exactly, and no child
    process is left behind."""
    runs = F.model_runs(cfg, "FB", [0, 1], duration_s=30.0)
    before = _children()
    one = F.fit(runs).to_dict()
    two = F.fit(runs, parallel=True).to_dict()
    assert _children() == before
    assert one.pop("seconds") > 0 and two.pop("seconds") > 0
    assert one["converged"] and one["evaluations"] > 100
    assert one == two


def _pid_job(state, k: int) -> tuple[int, int]:
    return k * state, os.getpid()


def test_the_twin_is_another_process_and_the_order_is_kept():
    with tw.Twin(3) as t:
        got = t.map(_pid_job, [(k,) for k in range(7)])
        assert t.pid != os.getpid() and t.pid in _children()
        pid = t.pid
    assert [v for v, _ in got] == [3 * k for k in range(7)]
    assert {p for _, p in got[0::2]} == {os.getpid()} and {p for _, p in got[1::2]} == {pid}
    assert pid not in _children()  # reaped


def _die_in_twin(parent: int, k: int) -> int:
    if os.getpid() != parent:
        os._exit(9)  # the twin dies mid-batch (as if killed)
    return k + 1


def _fail_in_twin(parent: int, k: int) -> int:
    if os.getpid() != parent:
        raise RuntimeError("twin")
    if k == 3:
        raise ValueError(f"job {k}")
    return k


def test_a_twin_that_dies_leaves_its_share_to_the_parent():
    with tw.Twin(os.getpid()) as t:
        assert t.map(_die_in_twin, [(k,) for k in range(5)]) == [1, 2, 3, 4, 5]
        assert t.conn is None  # closed: later batches run here
        assert t.map(_die_in_twin, [(k,) for k in range(3)]) == [1, 2, 3]


def test_a_job_that_fails_in_the_twin_is_run_again_here_and_raises_as_serially():
    with tw.Twin(os.getpid()) as t:
        assert t.map(_fail_in_twin, [(0,), (1,), (2,)]) == [0, 1, 2]
        with pytest.raises(ValueError, match="job 3"):
            t.map(_fail_in_twin, [(2,), (3,)])


def test_the_scan_through_the_twin_is_the_scan(cfg):
    runs = F.model_runs(cfg, "RLFF", [0], duration_s=20.0)
    r0 = runs[0]
    ey = F._delay_range(r0, "tau_e_y_s", {})
    ep = F._delay_range(r0, "tau_e_phi_s", {})
    one = F.scan_delays(runs, dict(r0.defaults), ey, ep)
    jobs = F._Jobs(F.Problem(runs, "pem", {}), None, False)
    with tw.Twin(jobs) as t:
        two = F.scan_delays(runs, dict(r0.defaults), ey, ep,
                            run=lambda fn, js: jobs.run(t, fn, js))
    np.testing.assert_array_equal(one.rss, two.rss)
    assert one.candidates == two.candidates


def test_the_twin_of_a_killed_parent_exits():
    """kill -9 of the fitting process: its twin sees its pipe close and exits (no orphan
    left computing)."""
    code = ("import os, sys, time\n"
            "from pilot_models.twin import Twin\n"
            "t = Twin(None)\n"
            "print(t.pid, flush=True)\n"
            "time.sleep(60)\n")
    root = str(Path(__file__).resolve().parents[2])
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONPATH": root})
    try:
        pid = int(p.stdout.readline())
        assert Path(f"/proc/{pid}").exists()
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
            except (FileNotFoundError, ProcessLookupError):
                break
            if state == "Z":
                break
            time.sleep(0.05)
        else:
            pytest.fail(f"the twin {pid} outlived its parent by 10 s")
    finally:
        if p.poll() is None:
            p.kill()
