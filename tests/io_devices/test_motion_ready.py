"""Pre-positioning: with --motion the simulator streams the run's start pose ("ready") until
the bridge reports TRACKING, and only then flies tick 0, so the cabin follows the cue from the
first tick; with no bridge answering the run does not start (exit 2, one line, nothing
recorded)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from motion_setup import BRIDGE_YAML, free_port

from app.cli import main
from io_devices.bridge_log import tracking

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def test_the_platform_tracks_from_the_first_tick_to_the_last(tmp_path, capsys):
    port, cport = free_port(), free_port()
    endpoint, control = f"tcp://127.0.0.1:{port}", f"tcp://127.0.0.1:{cport}"
    log = tmp_path / "b.jsonl"
    (tmp_path / "bridge.yaml").write_text(BRIDGE_YAML)
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "bridge", "--platform", "sim", "--endpoint", endpoint,
         "--control", control, "--log", str(log), "--config", str(tmp_path / "bridge.yaml")],
        cwd=ROOT, env=ENV, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)  # the simulator waits for the bridge's answer anyway (up to 3 s)
        lab = tmp_path / "lab.yaml"
        lab.write_text(f"bridge: {{control: '{control}'}}\n")
        rec = tmp_path / "r.lrrun"
        rc = main(["headless", "--realtime", "--duration", "3", "--motion", endpoint,
                   "--config", str(lab), "--record", str(rec), "--json"])
        res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert rc == 0 and res["complete"]
        t = res["timing"]
        assert t["platform_states"] == [[0, "TRACKING", "on the commanded pose"]]
        assert not t["platform_left_tracking"] and t["platform_ready_s"] > 0.5  # it engaged
        assert not any("platform" in r for r in res["verdict_reasons"])
        time.sleep(0.5)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(20)
    ticks = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    ticks = [r for r in ticks if r["kind"] == "tick"]
    acting = [r for r in ticks if (r["msg_t"] or 0) >= 0.05]
    end = next(i for i, r in enumerate(acting) if round(r["msg_t"] / 0.01) == 299)
    # every bridge tick that acts on a run message, from 0.05 s to the last, is TRACKING
    # (the last run message and "end" can arrive in one bridge tick: that one may fade)
    assert len(acting[:end]) > 400 and {r["state"] for r in acting[:end]} == {
        "TRACKING"}
    # and the ticks before the run held the start pose the run began from
    before = [r for r in ticks if r["msg_t"] == 0.0 and r["state"] == "TRACKING"]
    assert before and abs(before[-1]["lateral"] - (0.06 * (0.0 - 60.96))) < 0.002
    # the pose sent on every one of those ticks is the cue at the same instant (from the
    # messages around it, io_devices/bridge_log.py) within 2 mrad and 1 cm (issue 11)
    lines = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    rep = tracking(lines)
    assert rep["states"] == ["TRACKING"] and rep["ticks_compared"] > 500
    assert rep["roll_mrad"]["max"] <= 2.0 and rep["lateral_mm"]["max"] <= 10.0, rep
    # the bridge's side of the latency: each valid message's age on arrival, per tick and
    # in the footer (n, p50, p99, max); the same numbers both ways
    foot = lines[-1]
    arr = sorted(r["arrival_age_ms"] for r in ticks if r.get("arrival_age_ms") is not None)
    a = foot["arrival_age_ms"]
    assert a["n"] >= len(arr) > 300 and 0.0 <= a["p50"] <= a["p99"] <= a["max"] <= 250.0
    assert a["max"] >= arr[-1] - 1e-3  # a tick logs the newest of its messages only


def test_no_bridge_answering_means_no_run(tmp_path, capsys):
    lab = tmp_path / "lab.yaml"
    lab.write_text(f"bridge: {{control: 'tcp://127.0.0.1:{free_port()}'}}\n")
    rec = tmp_path / "r.lrrun"
    rc = main(["headless", "--realtime", "--duration", "1", "--config", str(lab),
               "--motion", f"tcp://127.0.0.1:{free_port()}", "--record", str(rec)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no bridge answers" in err[0]
    assert not rec.exists()  # nothing recorded: the run never started
