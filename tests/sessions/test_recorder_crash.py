"""The recorder under every ending: kill -9 of a real-time run, Ctrl-C, an exception, an
abort, and a file that already exists."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest

from app.cli import main as cli
from app.clock import SimClock
from app.loop import RunAborted, run
from pilot_models.model_pilot import ModelPilot
from plant import channels as ch
from sessions.recorder import Recorder
from sessions.runfile import read_run
from sessions.session import SessionRunner

ROOT = Path(__file__).resolve().parents[2]

CHILD = r"""
import sys, time
from app.loop import SinkBase, run
from pilot_models.model_pilot import ModelPilot
from sessions.recorder import Recorder
from app.clock import WallClock
from sessions.session import Measurement, Protocol, SessionRunner, Training

class Started(SinkBase):
    def on_frame(self, k, frame):
        if k == 0:
            print(f"T0 {time.time() - float(frame[1])!r}", flush=True)  # tick 0 start

r = SessionRunner(sys.argv[1], "K9", protocol=Protocol(
    training=Training(rule="fixed", runs=1), measurement=Measurement(runs=1)))
plan = r.next_plan()
r.fly_next(lambda plan, path: run(plan.config, WallClock(100.0), ModelPilot(plan.config),
           [Started(), Recorder(path, plan.meta)], seed=plan.seed, duration_s=60.0))
"""


def _start_child(tmp_path: Path) -> tuple[subprocess.Popen, float]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(tmp_path / "DATA")], cwd=ROOT, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    line = proc.stdout.readline()
    if not line.startswith("T0 "):
        proc.kill()
        raise AssertionError(f"child did not start: {line!r} {proc.stderr.read()}")
    return proc, float(line.split()[1])


def test_kill_9_loses_at_most_the_last_second(tmp_path, capsys):
    proc, t0 = _start_child(tmp_path)
    time.sleep(random.uniform(1.2, 3.0))
    t_kill = time.time()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    ran = (t_kill - t0) * 100.0  # ticks started before the kill (real time, 100 Hz)
    ses = tmp_path / "DATA" / "sub-K9" / "ses-01"
    path = ses / "sub-K9_ses-01_run-001.lrrun"
    d = read_run(path)
    assert not d.complete and d.footer is None and not d.damaged
    assert ran - 100 <= d.n_ticks <= ran + 2, (ran, d.n_ticks)
    assert np.array_equal(d.channels["t"], np.arange(d.n_ticks) * 0.01)
    assert d.header["run"]["subject"] == "K9" and d.header["run"]["kind"] == "training"
    # export works on it, with a warning
    assert cli(["export", str(path), "--to", "npz", "--out", str(tmp_path / "k.npz")]) == 0
    assert "incomplete run" in capsys.readouterr().err
    assert np.array_equal(np.load(tmp_path / "k.npz")["y"], d.channels["y"])
    # summary shows it as not complete
    assert cli(["summary", str(ses), "--no-plot"]) == 0
    out = capsys.readouterr().out
    assert "   1  training" in out and "NO" in out and "torn" in out
    # the same session resumes at run 2 and counts run 1 as aborted
    r = SessionRunner(tmp_path / "DATA", "K9")
    assert r.recovered == [1] and r.runs[0]["complete"] is False
    plan = r.next_plan()
    assert plan.number == 2 and plan.kind == "training"
    assert plan.path.name == "sub-K9_ses-01_run-002.lrrun"


def test_ctrl_c_writes_a_footer(tmp_path):
    proc, t0 = _start_child(tmp_path)
    time.sleep(0.8)
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        err = proc.communicate()[1][-2000:]
        raise AssertionError(f"no exit 60 s after Ctrl-C: {err}") from None
    d = read_run(tmp_path / "DATA" / "sub-K9" / "ses-01" / "sub-K9_ses-01_run-001.lrrun")
    assert d.footer is not None and d.footer["complete"] is False
    assert d.footer["reason"] == "interrupted" and not d.complete and not d.damaged
    assert d.footer["ticks"] == d.n_ticks > 50
    assert any(e["name"] == "abort" and e["reason"] == "interrupted" for e in d.events)
    # the sidecar got the outcome before the program ended
    r = SessionRunner(tmp_path / "DATA", "K9")
    assert r.recovered == [] and r.runs[0]["reason"].startswith("KeyboardInterrupt")


class Failing(ModelPilot):
    def __init__(self, cfg, at, exc):
        super().__init__(cfg)
        self.at, self.exc, self.k = at, exc, 0

    def read(self, frame):
        if self.k == self.at:
            raise self.exc
        self.k += 1
        return super().read(frame)


@pytest.mark.parametrize(
    "exc, reason",
    [(RunAborted("joystick lost"), "joystick lost"),
     (ZeroDivisionError("boom"), "error: ZeroDivisionError: boom")],
)
def test_footer_on_abort_and_exception(tmp_path, cfg, exc, reason):
    path = tmp_path / "r.lrrun"
    if isinstance(exc, RunAborted):
        run(cfg, SimClock(), Failing(cfg, 321, exc), [Recorder(path)], duration_s=5)
    else:
        with pytest.raises(ZeroDivisionError):
            run(cfg, SimClock(), Failing(cfg, 321, exc), [Recorder(path)], duration_s=5)
    with open(path, "rb") as f:
        recs = list(msgpack.Unpacker(f, raw=False))
    assert recs[-1]["kind"] == "footer" and recs[-1]["reason"] == reason
    assert recs[-1]["complete"] is False and recs[-1]["ticks"] == 321
    assert read_run(path).n_ticks == 321


def test_refuses_to_overwrite(tmp_path, cfg, capsys):
    path = tmp_path / "deep" / "er" / "r.lrrun"
    run(cfg, SimClock(), ModelPilot(cfg), [Recorder(path)], duration_s=1)  # creates the dirs
    before = path.read_bytes()
    with pytest.raises(Exception, match="already exists"):
        Recorder(path)
    assert cli(["headless", "--duration", "1", "--record", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "already exists" in err and "Traceback" not in err
    assert path.read_bytes() == before
    # and a file appearing between the check and the start is not overwritten either
    late = tmp_path / "late.lrrun"
    rec = Recorder(late)
    late.write_bytes(b"someone else's")
    with pytest.raises(Exception, match="already exists"):
        run(cfg, SimClock(), ModelPilot(cfg), [rec], duration_s=1)
    assert late.read_bytes() == b"someone else's"


def test_headless_record_round_trip(tmp_path, capsys):
    path = tmp_path / "h.lrrun"
    assert cli(["headless", "--pilot", "FB", "--seed", "4", "--duration", "6",
                "--record", str(path), "--json"]) == 0
    d = read_run(path)
    assert d.complete and d.n_ticks == 600 and d.run["pilot"] == "FB" and d.run["seed"] == 4
    assert d.config.timing.duration_s == 6.0


class StallingRecorder(Recorder):
    """A disk that stalls for a second on the first block (longer than one stall wait)."""

    stall_wait_s = 0.02

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self._stalled = False

    def _encode(self, item):
        if isinstance(item, tuple) and not self._stalled:
            self._stalled = True
            time.sleep(1.0)
        return super()._encode(item)


def test_a_stalled_disk_never_lets_the_loop_overwrite_an_unwritten_block(tmp_path, cfg):
    """The ring of block slots is small (queue_blocks=2: 4 slots, 6 blocks): while the writer
    is stuck on block 0, the loop must wait for it, however long, rather than copy block 4
    into block 0's slot (which the writer would then write, with a valid CRC, as block 0)."""
    from app.loop import SinkBase

    class Capture(SinkBase):
        def __init__(self):
            self.frames = []

        def on_frame(self, k, frame):
            self.frames.append(frame.copy())

    path = tmp_path / "r.lrrun"
    cap = Capture()
    rec = StallingRecorder(path, queue_blocks=2)
    run(cfg, SimClock(), ModelPilot(cfg), [cap, rec], seed=3, duration_s=3.0)
    assert len(rec._ring) == 4 and rec.stalls >= 1
    frames = np.array(cap.frames)
    d = read_run(path)
    assert d.complete and d.n_ticks == 300 == len(frames)
    for name, arr in d.channels.items():
        assert np.array_equal(arr, frames[:, ch.INDEX[name]]), name


def test_a_second_ctrl_c_during_the_abort_still_writes_the_run(tmp_path, cfg):
    """Ctrl-C at tick 420, and an impatient second one while the sinks are told of the
    abort: every tick and the footer still reach the file."""
    from app.loop import SinkBase

    class Impatient(SinkBase):
        def on_frame(self, k, frame):
            if k == 420:
                raise KeyboardInterrupt

        def on_event(self, k, name, data):
            if name == "abort":
                raise KeyboardInterrupt

    path = tmp_path / "r.lrrun"
    with pytest.raises(KeyboardInterrupt):
        run(cfg, SimClock(), ModelPilot(cfg), [Impatient(), Recorder(path)], duration_s=10)
    d = read_run(path)
    assert d.footer is not None and d.footer["reason"] == "interrupted"
    assert d.n_ticks == 420 == d.footer["ticks"]


def test_unwritable_folder_is_one_line_exit_2(tmp_path):
    """A recording that cannot even start is a user error (exit 2, one line), not a crash."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    r = subprocess.run(
        [sys.executable, "-m", "app", "headless", "--duration", "1", "--record",
         str(blocker / "sub" / "r.lrrun")],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert str(blocker / "sub") in r.stderr
