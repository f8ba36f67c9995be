"""The bridge's loop runs under SCHED_FIFO (``bridge.rt_priority``, 20: above the simulator's
tick): at normal priority it stalled up to ~120 ms beside CPU hogs while a person sat on the
platform it commands. Refused, it says so in one line and its log's header says what it got;
run inside another program (a test), it gives that program's thread its policy back."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from motion_setup import Bridge, free_port

from app.cli import main
from tests.app.test_lab_clock import DROP_RT, PROBE_RT

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _granted() -> bool:
    r = subprocess.run([sys.executable, "-c", PROBE_RT], capture_output=True, text=True,
                       timeout=60)
    return r.stdout.strip() == "1"


def _header(log: Path) -> dict:
    return json.loads(log.read_text().splitlines()[0])


def test_the_bridge_and_its_io_thread_run_real_time_where_granted(tmp_path):
    granted = _granted()
    b = Bridge(tmp_path, "--platform", "null")
    try:
        head = _header(b.log)
        task = Path(f"/proc/{b.proc.pid}/task")
        # the loop (the main thread) and the threads started after it asked: ZMQ's I/O and
        # reaper threads (BLAS's worker, started by numpy's import before, stays as it was)
        ours = {int(t.name): (t / "comm").read_text().strip() for t in task.iterdir()}
        ours = {t: n for t, n in ours.items() if t == b.proc.pid or n.startswith("ZMQbg")}
        policies = {n: os.sched_getscheduler(t) for t, n in ours.items()}
        if granted:
            assert head["priority"] == "SCHED_FIFO 20"
            assert "ZMQbg/IO/0" in policies and set(policies.values()) == {os.SCHED_FIFO}, \
                policies
            assert "warning" not in b.stderr()
        else:
            assert head["priority"].startswith("normal (SCHED_FIFO 20 refused")
    finally:
        b.close()


def test_refused_it_is_one_warning_line_and_the_bridge_still_runs(tmp_path):
    log = tmp_path / "b.jsonl"
    code = DROP_RT + (
        "import runpy, sys\n"
        f"sys.argv = ['lrsim', 'bridge', '--platform', 'null', '--max-seconds', '0.3',"
        f" '--endpoint', 'tcp://127.0.0.1:{free_port()}',"
        f" '--control', 'tcp://127.0.0.1:{free_port()}', '--log', {str(log)!r}]\n"
        "runpy.run_module('app', run_name='__main__')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       env=ENV, timeout=60)
    assert r.returncode == 0, r.stderr
    warnings = [ln for ln in r.stderr.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and "SCHED_FIFO 20 refused" in warnings[0], r.stderr
    assert "Traceback" not in r.stderr
    assert _header(log)["priority"].startswith("normal (SCHED_FIFO 20 refused")


def test_rt_priority_0_asks_for_nothing_and_says_nothing(tmp_path, capsys):
    log = tmp_path / "b.jsonl"
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    rc = main(["bridge", "--platform", "null", "--max-seconds", "0.2", "--rt-priority", "0",
               "--endpoint", f"tcp://127.0.0.1:{free_port()}",
               "--control", f"tcp://127.0.0.1:{free_port()}", "--log", str(log)])
    assert rc == 0 and "warning" not in capsys.readouterr().err
    assert _header(log)["priority"] == "normal (not asked)"
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_a_bridge_run_in_process_gives_the_thread_its_policy_back(tmp_path, capsys):
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    rc = main(["bridge", "--platform", "null", "--max-seconds", "0.2",
               "--endpoint", f"tcp://127.0.0.1:{free_port()}",
               "--control", f"tcp://127.0.0.1:{free_port()}"])
    assert rc == 0
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
    # and a refusal before the loop (a port that cannot be bound) too
    port = free_port()
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen()
        rc = main(["bridge", "--platform", "null", "--max-seconds", "0.2",
                   "--endpoint", f"tcp://127.0.0.1:{port}",
                   "--control", f"tcp://127.0.0.1:{free_port()}"])
    assert rc == 2 and "cannot bind" in capsys.readouterr().err
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_an_out_of_range_priority_is_one_line(capsys):
    rc = main(["bridge", "--rt-priority", "100"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "bridge.rt_priority" in err[0], err
