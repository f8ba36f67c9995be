"""``lrsim bench lsl``: the per-tick cost of the Lab Streaming Layer sink on this machine.

``LslSink.on_frame`` (the tick's LSL time from the clock's origin, one C push of the loop's
own frame buffer, markers when the tick has events) against a named alternative in the same
run: pylsl's own ``StreamOutlet.push_sample`` of the same frame (it builds a ctypes array
per call). Target <= 20 us a tick. Medians of batch medians; an inlet in another process
consumes the stream, as LabRecorder would, so the outlet's buffer really is drained.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from app.commands import bench_harness as h

INLET = r"""
import sys, time, pylsl
d = pylsl.resolve_byprop("source_id", sys.argv[1], 1, 20)
inlet = pylsl.StreamInlet(d[0], max_buflen=30)
inlet.open_stream(10)
print("ready", flush=True)
end = time.monotonic() + float(sys.argv[2])
n = 0
while time.monotonic() < end:
    x, _ = inlet.pull_chunk(timeout=0.1)
    n += len(x)
print(n, flush=True)
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ticks", type=int, default=20000,
                   help="pushed frames, shared by the repeats (20000)")


def measure_lsl(args: argparse.Namespace) -> h.Report:
    from app.config import load_config
    from app.errors import UsageError
    from io_devices.lsl import LslSink, LslStreams
    from plant.helicopter import Plant
    from plant.protocols import RunInfo
    from plant.timeline import Timeline

    if not 100 <= args.ticks <= 10_000_000:
        raise UsageError(f"--ticks {args.ticks}: must be within 100..10000000")
    cfg = load_config()
    # this bench's own data stream, by its source id: another "lrsim" stream on the network
    # (a run, or a test's outlet not yet gone) must not take the inlet (the markers are not
    # part of the per-tick cost)
    own = f"lrsim-bench-{os.getpid()}"
    streams = LslStreams(cfg.timing.rate_hz, own)
    name = f"{own}-data"
    seconds = 30.0 + args.ticks * 2e-5
    rx = subprocess.Popen([sys.executable, "-c", INLET, name, str(seconds)],
                          stdout=subprocess.PIPE, text=True)
    try:
        if not streams.data.wait_for_consumers(20.0):
            raise UsageError("bench lsl: the inlet process did not connect")

        class Clock:
            origin, speed = time.perf_counter(), 1.0

        sink = LslSink(streams)
        info = RunInfo(cfg, Timeline.from_config(cfg), 0, {"input": "bench"}, (), {}, Clock())
        sink.start(info)
        frame = Plant.from_config(cfg).initial_frame()
        outlet = streams.data

        def plain(k: int, fr) -> None:
            outlet.push_sample(fr, 0.0)

        each = args.ticks // args.repeats
        costs = h.measure([
            h.Case("sink", "LslSink.on_frame (tick stamp + one C push of the frame)",
                 lambda _: h.per_call(sink.on_frame, frame, each), timed=False),
            h.Case("push_sample", "pylsl StreamOutlet.push_sample of the same frame",
                 lambda _: h.per_call(plain, frame, each), timed=False),
        ], args.repeats)
    finally:
        rx.kill()
        rx.wait(5)
        streams.close()
    c_sink = costs.median("sink") * 1e6
    c_plain = costs.median("push_sample") * 1e6
    res = {"sink_us_per_tick": c_sink, "push_sample_us_per_tick": c_plain,
           "target_us": 20.0}
    table = h.Table(
        f"LSL cost per tick (target <= 20 us), medians of batch medians, {each} ticks a repeat:",
        costs, [h.Column("us/tick", f=lambda s: s * 1e6, fmt=".1f")],
        ratios=[h.Ratio("push_sample", "sink", "pylsl push_sample vs the sink",
                      "push_sample_over_sink", fmt=".2f")],
    )
    return h.Report([table], [], res)


BENCH = h.Bench("Lab Streaming Layer: per-tick cost of the LSL sink vs pylsl's push_sample",
              measure_lsl, add_arguments, repeats=5,
              repeats_help="interleaved rounds of the cost comparison")
