"""``lrsim bench motion``: the motion stream's numbers on this machine.

1. Send-to-receive latency on loopback TCP: a subscriber in another process (binding, like the
   bridge) stamps each message's arrival against its ``stamp_ns`` (one monotonic clock on one
   host). Targets: median and p99 <= 1 ms.
2. Per-tick cost of publishing: ``MotionPublisher.on_frame`` (cue + msgpack + NOBLOCK send)
   against a named alternative in the same run, the same cue sent as JSON over the same socket.
   Target <= 20 us a tick. Medians of batch medians.
3. With ``--tracking S``: how closely a real bridge's pose followed the cue of a real-time run
   (docs/MOTION.md "Tracking accuracy").
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import subprocess
import sys
import time

from app.commands import bench_harness as h

RECEIVER = r"""
import json, sys, time, zmq
port, n, timeout = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
import msgpack
ctx = zmq.Context()
sub = ctx.socket(zmq.SUB)
sub.setsockopt(zmq.SUBSCRIBE, b"")
sub.setsockopt(zmq.RCVHWM, 100000)
sub.bind(f"tcp://127.0.0.1:{port}")
print("ready", flush=True)
lat = []
deadline = time.monotonic() + timeout
while len(lat) < n and time.monotonic() < deadline:
    if sub.poll(100):
        data = sub.recv()
        now = time.monotonic_ns()
        m = msgpack.unpackb(data)
        if m.get("mode") == "run":
            lat.append(now - m["stamp_ns"])
print(json.dumps(lat), flush=True)
ctx.destroy(linger=0)
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg

    p.add_argument("--messages", type=int, default=2000, help="latency messages (default 2000)")
    p.add_argument("--rate", type=float, default=500.0, help="latency send rate, Hz (500)")
    p.add_argument("--ticks", type=int, default=20000,
                   help="publish-cost ticks, shared by the repeats (20000)")
    p.add_argument("--tracking", type=float, default=0.0, metavar="S",
                   help="also fly an S-second `lrsim headless --realtime --motion` run to a "
                        "real `lrsim bridge --platform sim` (default limits) and report how "
                        "closely the pose followed the cue (0: skip; 15 is a good length)")
    p.add_argument("--tracking-rt", type=int, default=0, metavar="N",
                   help="with --tracking: the bridge and the run under SCHED_FIFO priority N "
                        "(Linux, needs CAP_SYS_NICE), so a busy machine's scheduling does not "
                        "hide the tracking (default 0: normal priority)")
    add_config_arg(p)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def measure_tracking(seconds: float, rt: int = 0) -> dict:
    """Fly ``seconds`` of ``lrsim headless --realtime --motion`` (model pilot) to a real
    ``lrsim bridge --platform sim`` with the default limits, both as processes, and read the
    bridge's log: the pose against the cue at the same instant and against the newest
    message (io_devices/bridge_log.py), and whether every such tick was TRACKING."""
    import os
    import signal
    import tempfile
    from pathlib import Path

    from app.errors import UsageError
    from io_devices.bridge_log import read_log, tracking

    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    port, cport = _free_port(), _free_port()
    ep, ctl = f"tcp://127.0.0.1:{port}", f"tcp://127.0.0.1:{cport}"
    with tempfile.TemporaryDirectory(prefix="lrsim-bench-motion-") as d:
        log = Path(d) / "bridge.jsonl"
        lab = Path(d) / "lab.yaml"
        lab.write_text(f"bridge: {{control: '{ctl}'}}\n")
        bridge = subprocess.Popen(
            [sys.executable, "-m", "app", "bridge", "--platform", "sim", "--endpoint", ep,
             "--control", ctl, "--log", str(log)], cwd=root, env=env,
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=(lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt)))
            if rt > 0 else None)
        try:
            time.sleep(1.0)
            sim = subprocess.run(
                [sys.executable, "-m", "app", "headless", "--realtime", "--duration",
                 f"{seconds:g}", "--motion", ep, "--config", str(lab), "--json",
                 *(["--rt-priority", str(rt)] if rt > 0 else [])],
                cwd=root, env=env, capture_output=True, text=True, timeout=seconds + 90.0)
            time.sleep(0.3)
        finally:
            bridge.send_signal(signal.SIGTERM)
            try:
                bridge.wait(30)
            except subprocess.TimeoutExpired:
                bridge.kill()
                bridge.wait(5)
        if sim.returncode != 0:
            raise UsageError("bench motion --tracking: the headless run failed: "
                             + (sim.stderr.strip().splitlines() or ["?"])[-1])
        rep = tracking(read_log(log))
    timing = json.loads(sim.stdout.strip().splitlines()[-1]).get("timing", {})
    rep["sim_late_ticks"] = timing.get("late_ticks")
    rep["sim_lateness_max_ms"] = timing.get("lateness_max_ms")
    rep["seconds"] = seconds
    rep["rt_priority"] = rt
    return rep


def measure_motion(args: argparse.Namespace) -> h.Report:
    import numpy as np

    from app.commands.common import config_from_args
    from app.errors import UsageError
    from io_devices.motion import MotionPublisher, cue
    from plant.helicopter import Plant

    n, rate, ticks = args.messages, args.rate, args.ticks
    if not (10 <= n <= 10**6 and 1.0 <= rate <= 20000.0 and 200 <= ticks <= 10**7):
        raise UsageError("--messages 10..1e6, --rate 1..20000 Hz, --ticks 200..1e7")
    cfg = config_from_args(args, **{"motion.send_hwm": 1000})
    port = _free_port()
    rx = subprocess.Popen(
        [sys.executable, "-c", RECEIVER, str(port), str(n), str(n / rate + 10.0)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert rx.stdout is not None
        if rx.stdout.readline().strip() != "ready":
            raise UsageError("bench motion: the receiver process did not start")
        pub = MotionPublisher(f"tcp://127.0.0.1:{port}", cfg)
        if not pub.wait_connected(5.0):
            raise UsageError("bench motion: the receiver did not connect")
        plant = Plant.from_config(cfg)
        frame = plant.initial_frame()
        nxt = np.zeros_like(frame)
        plant.tick(0, frame, nxt, 0.01)
        # 1. latency, paced
        dt = 1.0 / rate
        t0 = time.monotonic()
        for k in range(n):
            wait = t0 + k * dt - time.monotonic()
            if wait > 0:  # sleep, not spin: the receiver needs the other core
                time.sleep(wait)
            pub.on_frame(k, frame)
        out, _ = rx.communicate(timeout=n / rate + 30.0)
        lat_us = [x / 1000.0 for x in json.loads(out.splitlines()[-1])]
        # 2. cost per tick, same socket: msgpack (the publisher) vs JSON
        sock = pub._sock
        import zmq

        rates = pub._rates

        def json_tick(k: int, fr) -> None:
            msg = {"v": 1, "seq": k, "t": float(fr[0]), "stamp_ns": time.monotonic_ns(),
                   **cue(fr, cfg, rates), "mode": "run"}
            try:
                sock.send(json.dumps(msg).encode(), zmq.NOBLOCK)
            except zmq.ZMQError:
                pass

        each = ticks // args.repeats
        costs = h.measure([
            h.Case("msgpack", "MotionPublisher.on_frame (cue + msgpack + NOBLOCK send)",
                 lambda _: h.per_call(pub.on_frame, frame, each), timed=False),
            h.Case("json", "the same cue as JSON over the same socket",
                 lambda _: h.per_call(json_tick, frame, each), timed=False),
        ], args.repeats)
        pub.close()
    finally:
        if rx.poll() is None:
            rx.kill()
            rx.wait(5)
    c_mp = costs.median("msgpack") * 1e6
    c_js = costs.median("json") * 1e6
    res = {
        "latency_messages": len(lat_us),
        "latency_median_us": statistics.median(lat_us) if lat_us else float("nan"),
        "latency_p99_us": _pct(lat_us, 0.99) if lat_us else float("nan"),
        "latency_max_us": max(lat_us) if lat_us else float("nan"),
        "latency_target_us": 1000.0,
        "publish_us_per_tick": c_mp,
        "publish_json_us_per_tick": c_js,
        "publish_target_us": 20.0,
    }
    latency = (
        f"  loopback latency ({len(lat_us)} messages at {rate:g} Hz, receiver in another "
        f"process): median {res['latency_median_us']:.0f} us, p99 {res['latency_p99_us']:.0f} "
        f"us, max {res['latency_max_us']:.0f} us (target p99 <= 1000 us)"
    )
    table = h.Table(
        f"publish cost per tick (target <= 20 us), medians of batch medians, {each} ticks a "
        "repeat:",
        costs,
        [h.Column("us/tick", f=lambda s: s * 1e6, fmt=".1f")],
        ratios=[h.Ratio("json", "msgpack", "JSON vs msgpack", "json_over_msgpack", fmt=".2f")],
    )
    notes = [latency]
    if args.tracking > 0:
        if not 1.0 <= args.tracking <= 600.0:
            raise UsageError(f"--tracking {args.tracking:g}: 1..600 s (or 0 to skip)")
        if not 0 <= args.tracking_rt <= 99:
            raise UsageError(f"--tracking-rt {args.tracking_rt}: 0..99")
        tr = measure_tracking(args.tracking, args.tracking_rt)
        res["tracking"] = tr
        r, y = tr["roll_mrad"], tr["lateral_mm"]
        rm, ym = tr["roll_vs_message_mrad"], tr["lateral_vs_message_mm"]
        fifo = f", SCHED_FIFO {tr['rt_priority']}" if tr["rt_priority"] else ""
        notes += [
            f"  tracking ({tr['seconds']:g} s run{fifo}, {tr['ticks_compared']} bridge ticks, "
            f"states "
            f"{'/'.join(tr['states'])}; simulator {tr['sim_late_ticks']} late ticks, worst "
            f"{tr['sim_lateness_max_ms']:.1f} ms): pose vs the cue at the same instant: roll "
            f"p50 {r['p50']:.3f} / p99 {r['p99']:.3f} / max {r['max']:.3f} mrad, lateral "
            f"p50 {y['p50']:.3f} / p99 {y['p99']:.3f} / max {y['max']:.3f} mm (bound 2 mrad, "
            f"10 mm)",
            f"  pose vs the newest message (includes the cue's motion over the message's age, "
            f"p50 {tr['age_ms']['p50']:.1f} / max {tr['age_ms']['max']:.1f} ms): roll "
            f"p50 {rm['p50']:.3f} / p99 {rm['p99']:.3f} / max {rm['max']:.3f} mrad, lateral "
            f"p50 {ym['p50']:.3f} / p99 {ym['p99']:.3f} / max {ym['max']:.3f} mm",
        ]
    return h.Report([table], notes, res)


BENCH = h.Bench("motion stream: loopback latency to another process, publish cost vs JSON",
              measure_motion, add_arguments, repeats=3,
              repeats_help="interleaved rounds of the publish-cost comparison")
