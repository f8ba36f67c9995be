"""``lrsim replay FILE --motion ENDPOINT``: the recorded run's motion cues re-streamed from the
replay loop into a real ``lrsim bridge --platform sim --log`` process over loopback TCP. The
bridge engages, tracks, and every command it logged is SPEC §10's cue of the recorded
sample it came from: roll = 0.5 phi, lateral = 0.06 (y - D/2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import zmq
from motion_setup import BRIDGE_YAML, free_port

from app.cli import main as cli
from app.clock import SimClock
from app.loop import run
from pilot_models.model_pilot import ModelPilot
from sessions.recorder import Recorder
from sessions.runfile import read_run

ROOT = Path(__file__).resolve().parents[2]

def _status(ctx: zmq.Context, control: str, timeout_s: float = 0.5) -> dict | None:
    req = ctx.socket(zmq.REQ)
    req.setsockopt(zmq.LINGER, 0)
    req.connect(control)
    try:
        req.send_string("status")
        if not req.poll(int(timeout_s * 1000)):
            return None
        return json.loads(req.recv())
    finally:
        req.close()


def _wait(ctx, control, proc, pred, timeout_s: float) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, "bridge exited"
        st = _status(ctx, control)
        if st is not None and pred(st):
            return st
        time.sleep(0.05)
    raise AssertionError(f"bridge: condition not met within {timeout_s} s")


def test_replay_restreams_the_recorded_cues_into_a_real_bridge(tmp_path, cfg, capsys):
    rec = tmp_path / "run.lrrun"
    run(cfg, SimClock(), ModelPilot(cfg), [Recorder(rec)], seed=5, duration_s=4.5)
    data = read_run(rec)
    phi, y = data.channels["phi"], data.channels["y"]
    half_d = data.config.target.distance_m / 2

    port, cport = free_port(), free_port()
    endpoint, control = f"tcp://127.0.0.1:{port}", f"tcp://127.0.0.1:{cport}"
    log = tmp_path / "bridge.jsonl"
    (tmp_path / "bridge.yaml").write_text(BRIDGE_YAML)
    lab = tmp_path / "lab.yaml"
    lab.write_text("display: {score_seconds: 0.0, width: 320, height: 180}\n"
                   f"bridge: {{control: '{control}'}}\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    ctx = zmq.Context()
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "bridge", "--platform", "sim", "--endpoint", endpoint,
         "--control", control, "--log", str(log), "--config", str(tmp_path / "bridge.yaml")],
        cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True,
    )
    try:
        _wait(ctx, control, proc, lambda st: st["state"] == "PARKED", 20.0)
        rc = cli(["replay", str(rec), "--motion", endpoint, "--config", str(lab), "--json"])
        out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert rc == 0 and out["complete"] and out["ticks"] == 450
        # the start pose ("ready") until the platform tracked it, then 450 run messages
        # (the stats are taken before close sends "end"); none dropped, the bridge
        # connected and TRACKING before tick 0
        t = out["timing"]
        assert out["motion"]["motion_dropped"] == 0 and out["motion"]["motion_connected"]
        assert out["motion"]["motion_sent"] > 450 + 10  # ready messages engaged the bridge
        assert t["platform_states"][0][:2] == [0, "TRACKING"] and t["platform_ready_s"] > 0
        assert not t["platform_left_tracking"]
        _wait(ctx, control, proc, lambda st: st["state"] in ("FADING", "PARKED"), 5.0)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        ctx.destroy(linger=0)
    err = proc.stderr.read()
    lines = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    ticks = [r for r in lines if r["kind"] == "tick"]
    states = [r["state"] for r in ticks]
    assert "ENGAGING" in states and "TRACKING" in states, err
    assert "FAULT" not in states and all(r["rejected"] == 0 for r in ticks)
    seen = set()
    for r in ticks:
        if r["msg_t"] is None:
            continue
        k = round(r["msg_t"] / 0.01)
        seen.add(k)
        # the bridge's latest command is the recorded sample's cue, bit for bit
        assert r["msg_roll"] == 0.5 * float(phi[k])
        assert r["msg_lateral"] == 0.06 * (float(y[k]) - half_d)
        if r["state"] in ("ENGAGING", "TRACKING"):
            # what it steers to is that command, extrapolated at most 20 ms at its rate
            assert abs(r["roll_cmd"] - r["msg_roll"]) <= 0.02 * 1.0 + 1e-12
            assert abs(r["lateral_cmd"] - r["msg_lateral"]) <= 0.02 * 3.0 + 1e-12
    # the stream covered the run, tick after tick, to its last sample
    assert max(seen) == 449 and len(seen) >= 0.8 * (449 - min(seen))
    tracking = [r for r in ticks if r["state"] == "TRACKING"]
    assert len(tracking) > 100  # > 0.5 s tracking the replay at 200 Hz
    # from the run's first message to its last the bridge tracked, never engaging mid-run
    first = next(i for i, r in enumerate(ticks) if (r["msg_t"] or 0) > 0)
    last = next(i for i, r in enumerate(ticks) if r["msg_t"] is not None
                and round(r["msg_t"] / 0.01) == 449)  # the tick the last run message acted
    # (the last run message and "end" can arrive in one bridge tick: that one may fade)
    assert {r["state"] for r in ticks[first:last]} == {"TRACKING"}
    assert all(abs(r["lateral"] - r["msg_lateral"]) < 0.05 for r in tracking)
