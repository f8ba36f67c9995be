"""MotionPublisher in the real loop, received by a real SUB socket over loopback TCP: the
message sequence, the cue formulas of SPEC §10 against the batch kernel, and the analytic
roll rate."""

from __future__ import annotations

import contextlib
import threading
import time

import msgpack
import numpy as np
import pytest
import zmq
from motion_setup import free_port

from app.clock import SimClock
from app.loop import run
from io_devices.motion import MotionPublisher
from io_devices.motion_protocol import Envelope, Message, decode
from pilot_models.batch import simulate
from pilot_models.model_pilot import ModelPilot
from plant import channels as ch
from plant.task import disturbance, disturbance_rate, disturbance_rate_terms


def test_disturbance_rate_is_the_derivative_of_the_disturbance(cfg) -> None:
    terms = disturbance_rate_terms(cfg)
    t = np.linspace(0.0, 60.0, 301)
    h = 1e-5
    numeric = (disturbance(t + h, cfg) - disturbance(t - h, cfg)) / (2 * h)
    exact = np.array([disturbance_rate(x, terms) for x in t])
    assert np.max(np.abs(exact - numeric)) < 1e-7
    assert np.max(np.abs(exact)) > 0.1  # rad/s: not trivially zero


@contextlib.contextmanager
def receiving(port: int, expect: int):
    """A SUB socket bound on ``port`` and a receiving thread, like the bridge's loop (a SUB
    socket attaches a new connection, and sends its subscription, only while its owner calls
    into it); yields the list the messages arrive in (up to ``expect``, 10 s at most)."""
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.setsockopt(zmq.LINGER, 0)
    sub.bind(f"tcp://127.0.0.1:{port}")
    msgs: list[bytes] = []
    done = threading.Event()

    def receive() -> None:
        deadline = time.monotonic() + 10.0
        while not done.is_set() and time.monotonic() < deadline and len(msgs) < expect:
            if sub.poll(5):
                msgs.append(sub.recv())

    th = threading.Thread(target=receive)
    th.start()
    try:
        yield msgs
        th.join(10.0)
    finally:
        done.set()
        th.join(10.0)
        ctx.destroy(linger=0)


def test_stream_of_a_run_matches_the_frames(cfg) -> None:
    cfg = cfg.replace(**{"motion.send_hwm": 1000})
    port = free_port()
    with receiving(port, 52) as msgs:
        pub = MotionPublisher(f"tcp://127.0.0.1:{port}", cfg)
        out = run(cfg, SimClock(100.0), ModelPilot(cfg), [pub], seed=3, duration_s=0.5)
        # the run's stats are taken before the sinks close, i.e. before the "end" message
        assert out.timing["motion_sent"] == 51 and out.timing["motion_dropped"] == 0
        assert pub.sent == 52
        assert out.timing["motion_connected"] is True
    decoded = [decode(m, Envelope()) for m in msgs]
    assert all(isinstance(m, Message) for m in decoded)
    assert [m.mode for m in decoded] == ["hold"] + ["run"] * 50 + ["end"]
    assert [m.seq for m in decoded] == list(range(52))
    assert all(len(m) < 256 for m in msgs)  # far below the bridge's size limit
    assert set(msgpack.unpackb(msgs[1])) == {
        "v", "seq", "t", "stamp_ns", "roll", "lateral", "roll_rate", "lateral_vel",
        "lateral_acc", "mode",
    }
    stamps = [m.stamp_ns for m in decoded]
    assert all(b >= a for a, b in zip(stamps, stamps[1:]))
    fr = simulate(cfg, seed=3, duration_s=0.5)
    terms = disturbance_rate_terms(cfg)
    runs = decoded[1:-1]
    for k, m in enumerate(runs):
        assert m.t == pytest.approx(k * 0.01, abs=1e-12)
        assert m.roll == pytest.approx(0.5 * fr[k, ch.PHI], abs=1e-12)
        assert m.lateral == pytest.approx(0.06 * (fr[k, ch.Y] - 121.92 / 2), abs=1e-12)
        assert m.lateral_vel == pytest.approx(0.06 * fr[k, ch.Y_DOT], abs=1e-12)
        assert m.lateral_acc == pytest.approx(0.06 * 9.81 * fr[k, ch.PHI], abs=1e-12)
        rate = 0.5 * (1.2 * fr[k, ch.U] + disturbance_rate(k * 0.01, terms))
        assert m.roll_rate == pytest.approx(rate, abs=1e-12)
    # the rate is the tick's slope: phi_u is a ramp over the held u, f_d is smooth
    slope = np.diff([m.roll for m in runs]) / 0.01
    assert np.max(np.abs(slope - [m.roll_rate for m in runs[:-1]])) < 0.01


def test_publishing_without_a_bridge_never_blocks_the_run(cfg) -> None:
    cfg = cfg.replace(**{"motion.connect_wait_s": 0.05})
    pub = MotionPublisher(f"tcp://127.0.0.1:{free_port()}", cfg)  # nobody listens
    out = run(cfg, SimClock(100.0), ModelPilot(cfg), [pub], seed=0, duration_s=2.0)
    assert out.complete and out.ticks == 200
    assert out.timing["motion_connected"] is False
    assert out.timing["motion_sent"] + out.timing["motion_dropped"] == 201  # hold + 200 runs
    assert pub.sent + pub.dropped == 202  # and the end


def test_bench_motion_runs_and_reports_both_alternatives(capsys) -> None:
    import json

    from app.cli import main

    assert main(["bench", "motion", "--messages", "50", "--ticks", "600", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert res["latency_messages"] == 50  # every paced message arrived in the other process
    assert res["latency_median_us"] > 0 and res["publish_us_per_tick"] > 0
    assert res["json_over_msgpack"] == pytest.approx(
        res["publish_json_us_per_tick"] / res["publish_us_per_tick"]
    )


def test_a_persistent_stream_spans_runs_with_holds_between(cfg) -> None:
    cfg = cfg.replace(**{"motion.send_hwm": 1000})
    port = free_port()
    with receiving(port, 46) as msgs:
        pub = MotionPublisher(f"tcp://127.0.0.1:{port}", cfg, persistent=True)
        for seed in (0, 1):
            run(cfg, SimClock(100.0), ModelPilot(cfg), [pub], seed=seed, duration_s=0.2)
        pub.hold()
        pub.shutdown()
    decoded = [decode(m, Envelope()) for m in msgs]
    run_ = ["hold"] + ["run"] * 20 + ["hold"]
    assert [m.mode for m in decoded] == run_ + run_ + ["hold", "end"]
    assert [m.seq for m in decoded] == list(range(len(decoded)))  # one stream: seq rises on


class _SlowStart:
    """A sink whose start takes 0.3 s (a window drawing its fonts, a recorder on a slow disk)."""

    def start(self, info) -> None:
        time.sleep(0.3)

    def on_frame(self, k, frame) -> None:
        pass

    def on_block(self, k0, rows) -> None:
        pass

    def on_event(self, k, name, data) -> None:
        pass

    def stats(self) -> dict:
        return {}

    def close(self, outcome=None) -> None:
        pass


def test_the_start_pose_streams_until_tick_0_not_only_until_the_stream_starts(cfg) -> None:
    """Prepared (the platform tracks the start pose), the ``ready`` stream goes on through the
    other sinks' starts and stops at the run's first tick: the bridge never sees a silence
    near its stale gap (100 ms) before the run, which would fade the platform at tick 0.
    Before, ``start`` stopped it: a 0.3 s silence here (and ~3 s on a loaded machine while
    the kernels loaded, which ``fly`` now does before ``prepare``)."""
    from io_devices.motion import start_pose

    port = free_port()
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.setsockopt(zmq.LINGER, 0)
    sub.bind(f"tcp://127.0.0.1:{port}")
    msgs: list[Message] = []

    def receive() -> None:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not (msgs and msgs[-1].mode == "end"):
            if sub.poll(5):
                msgs.append(decode(sub.recv(), Envelope()))

    th = threading.Thread(target=receive)
    th.start()
    try:
        pub = MotionPublisher(f"tcp://127.0.0.1:{port}", cfg.replace(**{"motion.send_hwm": 1000}))
        assert pub.wait_connected(5.0)
        pub.ready_pose = start_pose(cfg)
        pub._start_ready()
        time.sleep(0.1)
        run(cfg, SimClock(100.0), ModelPilot(cfg), [pub, _SlowStart()], seed=0,
            duration_s=0.2)
        th.join(20.0)
    finally:
        ctx.destroy(linger=0)
    modes = [m.mode for m in msgs]
    first = modes.index("run")
    assert set(modes[:first]) == {"ready"} and first >= 30  # 0.1 s + the 0.3 s start
    assert modes[first:] == ["run"] * 20 + ["end"]  # nothing after tick 0 but the run
    stamps = [m.stamp_ns * 1e-9 for m in msgs[: first + 1]]
    assert max(b - a for a, b in zip(stamps, stamps[1:])) < 0.05
