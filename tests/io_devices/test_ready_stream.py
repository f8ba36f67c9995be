"""The start pose's stream between runs comes from a process of its own
(io_devices/ready_stream.py): it keeps the bridge TRACKING while the simulator's interpreter
is held (a C call that never lets go of the lock, as a numba load or a big write does), hands
the stream to the run's ticks and back in seq order, and stops when the simulator is killed,
so that the bridge fades. Real ``lrsim bridge --platform sim --log`` processes, the bridge's
default stale gap (100 ms)."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import textwrap
import time
from pathlib import Path

from motion_setup import BRIDGE_YAML, ENV, PY, ROOT, Bridge

from io_devices.bridge_log import read_log, stream_silences

# the shared test bridge (motion_setup: a wider age limit than the default 50 ms for a loaded
# CI machine, fast lateral limits so that engaging from neutral takes about 2 s), but at the
# default stale gap, 100 ms: the silence this test is about
YAML = BRIDGE_YAML.replace("stale_ms: 300.0", "stale_ms: 100.0")
assert "stale_ms: 100.0" in YAML


def hold_the_interpreter(seconds: float) -> float:
    """One C call that holds the interpreter lock for about ``seconds`` (a backtracking
    regex, 2^n steps; ``re`` never releases the lock); how long it held it."""
    pat = re.compile(r"(a+)+$")
    t0 = time.perf_counter()
    pat.match("a" * 20 + "b")  # ~1-10 ms: long enough to time (16 was too short to be sure)
    one = max(time.perf_counter() - t0, 1e-6)
    # rounded up: between ``seconds`` and twice that (rounded, a fast machine held 0.497 s)
    n = 20 + max(0, math.ceil(math.log2(seconds / one)))
    t0 = time.perf_counter()
    pat.match("a" * n + "b")
    return time.perf_counter() - t0


def events(lines: list[dict]) -> list[str]:
    return [r["event"] for r in lines if r.get("event")]


def test_the_start_pose_streams_while_the_interpreter_is_held(tmp_path):
    from app.config import load_config
    from app.runs import Rig, RunSpec, fly

    bridge = Bridge(tmp_path, "--platform", "sim", yaml=YAML)
    held = []
    try:
        lab = tmp_path / "lab.yaml"
        lab.write_text(f"bridge: {{control: '{bridge.control}'}}\n")
        cfg = load_config(str(lab))
        with Rig.open(cfg, window=False, motion=bridge.endpoint) as rig:
            for i in range(2):
                out = fly(RunSpec(cfg, input="model", seed=i, realtime=True, duration_s=0.5,
                                  motion=bridge.endpoint), rig)
                assert out.complete and not out.timing["platform_left_tracking"]
                if i == 0:  # between the runs: the interpreter held for a second
                    held.append(hold_the_interpreter(1.0))
        time.sleep(0.2)
        assert bridge.terminate() == 0
    finally:
        bridge.close()
    assert held[0] > 0.5  # 5 stale gaps: a thread of this interpreter would have faded
    lines = read_log(bridge.log)
    # engaged once (run 1's start pose), TRACKING through run 1, the second between the runs
    # and run 2; the fade comes only at the end
    ev = events(lines)
    assert [e.split(":")[0] for e in ev] == [
        "PARKED->ENGAGING", "ENGAGING->TRACKING", "TRACKING->FADING", "FADING->PARKED"], ev
    assert ev[2].endswith(("end of stream", "stop requested")), ev
    # no silence near the stale gap, exact (consecutive seq) or at the bridge's arrivals,
    # including the two hand-overs between the ready process and the runs' ticks
    sil = stream_silences(lines)
    assert sil["ready_send_gap"]["ms"] < 50.0 and sil["handover_send_gap"]["ms"] < 50.0, sil
    assert sil["messages"] > 150
    foot = lines[-1]
    # one stream in seq order: nothing rejected (a reordered hand-over would be 'seq')
    assert foot["rejected"] == 0 and foot["streams"] == 1, foot


CHILD = """\
import sys, time
from app.config import load_config
from io_devices.motion import MotionPublisher
cfg = load_config(sys.argv[2])
pub = MotionPublisher(sys.argv[1], cfg, persistent=True)
pub.pre_position(cfg)
print(pub._ready.proc.pid, flush=True)
time.sleep(120)
"""


def _gone(pid: int) -> bool:
    """No such process, or a zombie nobody reaped (the container's init may not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def test_kill9_of_the_simulator_stops_the_stream_and_the_bridge_fades(tmp_path):
    bridge = Bridge(tmp_path, "--platform", "sim", yaml=YAML)
    sim = None
    try:
        lab = tmp_path / "lab.yaml"
        lab.write_text(f"bridge: {{control: '{bridge.control}'}}\n")
        sim = subprocess.Popen([PY, "-c", textwrap.dedent(CHILD), bridge.endpoint, str(lab)],
                               cwd=ROOT, env=ENV, stdout=subprocess.PIPE, text=True)
        ready_pid = int(sim.stdout.readline())
        bridge.wait_state("TRACKING", 60.0)
        assert not _gone(ready_pid)
        os.kill(sim.pid, signal.SIGKILL)
        sim.wait(10)
        deadline = time.monotonic() + 5.0
        while not _gone(ready_pid) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert _gone(ready_pid), "the ready stream outlived its simulator"
        bridge.wait_state("PARKED", 30.0)
        assert bridge.terminate() == 0
    finally:
        if sim is not None and sim.poll() is None:
            sim.kill()
            sim.wait(5)
        bridge.close()
    lines = read_log(bridge.log)
    ev = events(lines)
    assert [e.split(":")[0] for e in ev] == [
        "PARKED->ENGAGING", "ENGAGING->TRACKING", "TRACKING->FADING", "FADING->PARKED"], ev
    assert ev[2].endswith("stale stream"), ev  # no "end": the stream just stopped
    # after the fade began no message moved the platform again (no valid message arrived)
    fade = next(i for i, r in enumerate(lines) if "TRACKING->FADING" in r.get("event", ""))
    assert all(r.get("arrival_age_ms") is None for r in lines[fade:] if r["kind"] == "tick")


def test_the_ready_process_refuses_a_bad_endpoint_in_one_line(tmp_path):
    """A ready process that cannot connect says why, and the parent makes it a UsageError."""
    import pytest

    from io_devices.motion import ReadyStream
    from plant.errors import UsageError

    with pytest.raises(UsageError, match="did not start"):
        ReadyStream("nosuch://x", hwm=4, priority=0, curve=None)


def test_with_curve_the_ready_process_is_an_allowed_simulator(tmp_path):
    """The ready process gets the simulator's CURVE keys over its pipe: a CURVE bridge
    engages on its start pose and tracks it, with no authentication failure."""
    import json

    from app.config import load_config
    from io_devices.motion import MotionPublisher

    keys = tmp_path / "keys"
    made = subprocess.run([PY, "-m", "app", "bridge", "keys", str(keys)], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    paths = json.loads(made.stdout.splitlines()[-1])
    bridge = Bridge(tmp_path, "--platform", "sim", "--curve", str(keys), yaml=YAML)
    pub = None
    try:
        lab = tmp_path / "lab.yaml"
        lab.write_text(f"bridge: {{control: '{bridge.control}'}}\n"
                       f"motion:\n  curve_secret_key: {paths['client_secret']}\n"
                       f"  curve_server_key: {paths['server_public']}\n")
        cfg = load_config(str(lab))
        pub = MotionPublisher(bridge.endpoint, cfg, persistent=True)
        pub.pre_position(cfg)
        st = bridge.wait_state("TRACKING", 60.0)
        assert st["auth_failures"] == 0 and st["valid"] > 100 and st["rejected"] == 0, st
        pub.shutdown()  # "end": the bridge fades
        pub = None
        bridge.wait_state("PARKED", 30.0)
        assert bridge.terminate() == 0
    finally:
        if pub is not None:
            pub.shutdown()
        bridge.close()
    ev = events(read_log(bridge.log))
    assert ev[-2].endswith("TRACKING->FADING: end of stream"), ev


def test_a_ready_process_that_does_not_answer_stop_is_killed_and_seq_goes_past_it(
        monkeypatch):
    """The stop path's fallback: a ready process that cannot answer ``stop`` (stopped with
    SIGSTOP mid-stream) is killed after STOP_TIMEOUT_S, nothing arrives from it after that,
    and the seq the run goes on from is past every seq it sent (the bridge never sees a seq
    again or going back) and within two of the most it can have sent. A real process and
    a real ZMQ socket on loopback, in the bridge's place."""
    import msgpack
    import zmq

    from io_devices.motion import ReadyStream

    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.setsockopt(zmq.LINGER, 0)
    port = sub.bind_to_random_port("tcp://127.0.0.1")
    rs = ReadyStream(f"tcp://127.0.0.1:{port}", hwm=100, priority=0, curve=None)
    try:
        monkeypatch.setattr(ReadyStream, "STOP_TIMEOUT_S", 0.3)
        assert rs.start({"roll": 0.01, "lateral": -1.0}, seq=1000)
        seqs: list[int] = []
        deadline = time.monotonic() + 15
        while len(seqs) < 30 and time.monotonic() < deadline:
            if sub.poll(200):
                msg = msgpack.unpackb(sub.recv())
                assert msg["mode"] == "ready" and msg["lateral"] == -1.0
                seqs.append(msg["seq"])
        assert len(seqs) == 30 and seqs == list(range(1000, 1030))
        os.kill(rs.proc.pid, signal.SIGSTOP)
        t0 = time.monotonic()
        nxt, last_ns = rs.stop()
        took = time.monotonic() - t0
        assert 0.3 <= took < 5.0 and not rs.alive
        while sub.poll(300):  # what it sent before it was stopped, then nothing
            seqs.append(msgpack.unpackb(sub.recv())["seq"])
        assert seqs == list(range(1000, seqs[-1] + 1))
        assert nxt > seqs[-1] and last_ns > 0
        elapsed = (time.monotonic_ns() - rs.started_ns) / 1e9
        assert nxt <= 1000 + elapsed / ReadyStream.PERIOD_S + 2
    finally:
        rs.close()
        sub.close()
        ctx.term()
