"""Lab Streaming Layer: a real pylsl inlet on this machine receives every tick of a real-time
run with the run file's values, stamped with the tick's own wall time plus one constant, and
the markers of the run; the mapping is in the run file's footer; a session keeps one pair
of streams for all its runs; without pylsl, --lsl is one line and exit 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from plant import channels as ch
from sessions.runfile import read_run

pylsl = pytest.importorskip("pylsl")

SHORT = ("timing: {measurement_start_s: 1.0}\n"
         "target: {distance_m: 10.0, onsets_s: [3.0, 7.0], reposition_s: 2.0, countdown_s: 1.0}\n")
ENV = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy",
           PYTHONPATH=os.getcwd())


class Inlet(threading.Thread):
    """Resolves both lrsim streams, then pulls until the run_end marker (or 60 s)."""

    def __init__(self, until_marker: str = "run_end", count: int = 1) -> None:
        super().__init__(daemon=True)
        self.samples: list = []
        self.stamps: list = []
        self.markers: list[tuple[str, float]] = []
        self.until, self.count = until_marker, count
        self.info = None
        self.labels: list[tuple[str, str]] = []

    def run(self) -> None:
        d = pylsl.resolve_byprop("name", "lrsim", 1, 30)
        m = pylsl.resolve_byprop("name", "lrsim-markers", 1, 30)
        if not d or not m:
            return
        self.info = d[0]
        di = pylsl.StreamInlet(d[0], max_buflen=120)
        mi = pylsl.StreamInlet(m[0], max_buflen=120)
        di.open_stream(10)
        mi.open_stream(10)
        desc = di.info(10).desc().child("channels").child("channel")
        while not desc.empty():
            self.labels.append((desc.child_value("label"), desc.child_value("unit")))
            desc = desc.next_sibling()
        end = time.monotonic() + 60
        while time.monotonic() < end:
            x, ts = di.pull_chunk(timeout=0.05)
            self.samples += x
            self.stamps += ts
            mx, mts = mi.pull_chunk(timeout=0.0)
            self.markers += [(a[0], t) for a, t in zip(mx, mts)]
            if sum(a.startswith(self.until) for a, _ in self.markers) >= self.count:
                x, ts = di.pull_chunk(timeout=0.5)
                self.samples += x
                self.stamps += ts
                return


def test_an_inlet_gets_every_tick_with_the_run_files_values_and_stamps(tmp_path):
    cfg = tmp_path / "short.yaml"
    cfg.write_text(SHORT)
    rec = tmp_path / "r.lrrun"
    inlet = Inlet()
    inlet.start()
    p = subprocess.run(
        [sys.executable, "-m", "app", "headless", "--realtime", "--lsl", "--lsl-wait", "20",
         "--duration", "10", "--config", str(cfg), "--record", str(rec), "--json"],
        env=ENV, capture_output=True, text=True, timeout=90,
    )
    inlet.join(30)
    assert p.returncode == 0, p.stderr
    assert "INFO|" not in p.stderr  # liblsl's chatter is off
    d = read_run(rec)
    assert d.n_ticks == 1000
    got = np.array(inlet.samples)
    assert got.shape == (1000, ch.N_CHANNELS)
    for name, col in d.channels.items():  # every tick, every channel, bit for bit
        assert np.array_equal(got[:, ch.INDEX[name]], col), name
    offset = np.array(inlet.stamps) - d.channels["wall"]
    assert offset.max() - offset.min() < 1e-4  # one constant (within 0.1 ms)
    t = d.footer["timing"]
    assert t["lsl_samples"] == 1000
    assert offset[0] == pytest.approx(t["lsl_wall_origin_s"], abs=1e-6)
    assert abs(t["lsl_offset_end_s"] - t["lsl_offset_s"]) < 1e-3
    names = [m.split(" ", 1)[0] for m, _ in inlet.markers]
    assert names[0] == "run_start" and names[-1] == "run_end"
    assert names.count("onset") == 2 and "measurement_start" in names
    start = json.loads(inlet.markers[0][0].split(" ", 1)[1])
    assert start["lsl_wall_origin_s"] == pytest.approx(t["lsl_wall_origin_s"])
    # each marker carries the LSL time of its tick: the onsets at 3 s and 7 s of wall time
    onsets = [s for m, s in inlet.markers if m.startswith("onset")]
    walls = d.channels["wall"][[300, 700]]
    assert np.allclose(np.array(onsets) - walls, offset[0], atol=1e-6)
    end = json.loads(inlet.markers[-1][0].split(" ", 1)[1])
    assert end == {"complete": True, "reason": "completed", "ticks": 1000}
    # the stream's description names and units every channel
    assert inlet.labels == [(n, ch.UNITS.get(n, "")) for n in ch.NAMES]


def test_a_session_keeps_one_pair_of_streams_for_all_its_runs(tmp_path, cfg):
    """Two runs of a session through one rig: the inlet that connected once gets both runs,
    each between its run_start and run_end."""
    from app.runs import Rig, RunSpec, fly

    c = cfg.replace(**{"timing.measurement_start_s": 0.5})
    inlet = Inlet(count=2)
    inlet.start()
    with Rig.open(c, window=False, lsl=True) as rig:
        assert rig.lsl.wait_for_consumers(20)
        outs = [fly(RunSpec(c, input="model", seed=s, duration_s=1.0, realtime=True,
                            lsl=True, meta={"subject": "S1", "session": 1, "run": s + 1}),
                    rig) for s in (0, 1)]
        inlet.join(30)
    assert all(o.complete for o in outs)
    assert len(inlet.samples) == 200
    starts = [json.loads(m.split(" ", 1)[1]) for m, _ in inlet.markers
              if m.startswith("run_start")]
    assert [(s["subject"], s["run"]) for s in starts] == [("S1", 1), ("S1", 2)]


def test_lsl_wait_needs_lsl_and_a_missing_pylsl_is_one_line(tmp_path):
    from app.cli import main

    assert main(["headless", "--lsl-wait", "3", "--duration", "1"]) == 2
    # a Python without pylsl: the import fails, the message says how to install it
    code = ("import sys; sys.modules['pylsl'] = None; from app.cli import main; "
            "raise SystemExit(main(['headless', '--lsl', '--duration', '1']))")
    p = subprocess.run([sys.executable, "-c", code], env=ENV, capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "lrsim[lsl]" in lines[0]


def test_the_lsl_sink_conforms(cfg):
    from io_devices.lsl import LslSink, LslStreams
    from plant.checks import check_sink

    class Clock:  # what a started clock shows a sink
        origin, speed = time.perf_counter(), 1.0

    sink = LslSink(LslStreams(cfg.timing.rate_hz, "lrsim-check"))
    start = sink.start

    def start_with_clock(run):
        run.clock = Clock()
        start(run)

    sink.start = start_with_clock
    check_sink(sink, cfg)
    assert sink.pushed == 120



def test_bench_lsl_reports_both_costs(capsys):
    from app.cli import main

    assert main(["bench", "lsl", "--ticks", "400", "--repeats", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["target_us"] == 20.0
    for k in ("sink_us_per_tick", "push_sample_us_per_tick", "push_sample_over_sink"):
        assert np.isfinite(res[k]) and res[k] > 0
