"""Issue 13, finding 11: the bridge against a hostile local client. A real ``lrsim bridge``
process on loopback: multi-frame messages (the protocol is one frame a message) must never
move the platform nor count as valid, an out-of-range port is refused instead of binding
another one, a wildcard port says which one was bound, and a flood of control resets does not
flood the operator's terminal."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zmq
from motion_setup import Bridge, free_port

from io_devices.motion_protocol import encode

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _valid(seq: int, roll: float = 0.1, lateral: float = -3.0) -> bytes:
    return encode({"v": 1, "seq": seq, "t": seq * 0.01, "stamp_ns": time.monotonic_ns(),
                   "roll": roll, "lateral": lateral, "roll_rate": 0.0, "lateral_vel": 0.0,
                   "lateral_acc": 0.0, "mode": "run"})


def test_multi_frame_messages_are_refused_whole_and_never_move_the_platform(tmp_path):
    """Before the fix each frame of [valid, valid, valid] was taken as its own valid message:
    30 of them engaged the platform. Now every one is refused as multipart (its frames drained
    and counted) and the bridge stays PARKED with nothing valid."""
    b = Bridge(tmp_path)
    pub = b.ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    try:
        pub.connect(b.endpoint)
        time.sleep(0.5)  # the slow joiner
        n = 60
        for i in range(n):
            pub.send_multipart([_valid(3 * i + 1), _valid(3 * i + 2), _valid(3 * i + 3)])
            time.sleep(0.01)
        deadline = time.monotonic() + 10
        while b.request("status")["rejected"] < n and time.monotonic() < deadline:
            time.sleep(0.05)
        st = b.request("status")
        assert st["valid"] == 0 and st["rejected"] == n, st
        assert b.terminate() == 0
        _, ticks, foot = b.read_log()
        assert foot is not None
        assert foot["reasons"] == {"multipart": n}
        assert foot["multipart_frames"] == 2 * n
        assert {t["state"] for t in ticks} <= {"PARKED", "FADING"}
        assert max(abs(t["roll"]) + abs(t["lateral"]) for t in ticks) == 0.0
        err = b.stderr()
        assert "rejected (multipart: 3 frames" in err
    finally:
        pub.close()
        b.close()


def test_a_reset_flood_is_rate_limited_on_the_terminal(tmp_path):
    """300 resets from a local client: before the fix 300 lines; now at most one a second,
    and the rest said as a count."""
    b = Bridge(tmp_path)
    try:
        t0 = time.monotonic()
        for _ in range(300):
            assert "ok" in b.request("reset")
        elapsed = time.monotonic() - t0
        assert b.terminate() == 0
        err = b.stderr().splitlines()
        resets = [x for x in err if "operator reset:" in x]
        assert 1 <= len(resets) <= elapsed + 2, resets
        shown = len(resets)
        hidden = sum(int(re.search(r"\((\d+) more resets in between not shown\)", x)[1])
                     for x in resets if "in between not shown" in x)
        tail = [x for x in err if "more operator resets not shown" in x]
        hidden += sum(int(x.split("bridge: ")[1].split()[0]) for x in tail)
        assert shown + hidden == 300, err
    finally:
        b.close()


@pytest.mark.parametrize("endpoint, what", [
    ("tcp://127.0.0.1:99999", "--endpoint"),
    ("tcp://127.0.0.1:65536", "--endpoint"),
    ("tcp://127.0.0.1:-1", "--endpoint"),
    ("tcp://127.0.0.1:", "--endpoint"),
    ("tcp://127.0.0.1:99999", "--control"),
])
def test_an_out_of_range_port_is_refused_in_one_line(endpoint, what):
    """ZMQ took :99999 and bound port 34463 (99999 mod 65536) while saying :99999."""
    other = "--control" if what == "--endpoint" else "--endpoint"
    r = subprocess.run([PY, "-m", "app", "bridge", what, endpoint, other,
                        f"tcp://127.0.0.1:{free_port()}", "--max-seconds", "0.1"],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "is not within 1..65535" in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_a_wildcard_port_says_which_port_was_bound():
    r = subprocess.run([PY, "-m", "app", "bridge", "--endpoint", "tcp://127.0.0.1:0",
                        "--control", "tcp://127.0.0.1:*", "--max-seconds", "0.1"],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    first = r.stderr.splitlines()[0]
    ports = [int(w.rstrip(",").rsplit(":", 1)[1]) for w in first.split()
             if w.startswith("tcp://")]
    assert len(ports) == 2 and all(1 <= p <= 65535 for p in ports), first


def test_the_simulator_side_refuses_an_out_of_range_port_too():
    r = subprocess.run([PY, "-m", "app", "headless", "--duration", "0.5", "--motion",
                        "tcp://127.0.0.1:70000"],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "lrsim headless: --motion tcp://127.0.0.1:70000: port '70000' is not within 1..65535"]


@pytest.mark.parametrize("ep, bind, ok", [
    ("tcp://127.0.0.1:5556", False, True), ("tcp://127.0.0.1:0", True, True),
    ("tcp://127.0.0.1:*", True, True), ("tcp://127.0.0.1:0", False, False),
    ("tcp://[::1]:65535", False, True), ("tcp://127.0.0.1:65536", True, False),
    ("tcp://127.0.0.1", True, False), ("ipc:///tmp/x", True, True),
])
def test_endpoint_error(ep, bind, ok):
    from io_devices.motion_protocol import endpoint_error

    assert (endpoint_error(ep, bind=bind) is None) == ok
