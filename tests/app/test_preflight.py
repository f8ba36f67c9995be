"""``lrsim preflight`` against the real parts it checks: SDL's virtual joystick, a real
bridge process on loopback, the data folder's disk; one line per check, exit 0 only when all
pass, and each failure named with its number."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zmq
from motion_setup import free_port

from app.cli import main

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture()
def bridge(tmp_path):
    """A ``lrsim bridge --platform null`` on free loopback ports; yields its control address."""
    port, cport = free_port(), free_port()
    control = f"tcp://127.0.0.1:{cport}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "bridge", "--platform", "null", "--endpoint",
         f"tcp://127.0.0.1:{port}", "--control", control],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = zmq.Context()
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # until it answers
            s = ctx.socket(zmq.REQ)
            s.setsockopt(zmq.LINGER, 0)
            s.connect(control)
            s.send(b"status")
            if s.poll(500):
                s.recv()
                s.close()
                break
            s.close()
        yield control
    finally:
        ctx.destroy(linger=0)
        proc.kill()
        proc.wait(5)


def _cfg(tmp_path, control: str) -> Path:
    f = tmp_path / "lab.yaml"
    f.write_text(f"bridge: {{control: '{control}'}}\n")
    return f


def _run(capsys, *args) -> tuple[int, dict]:
    rc = main(["preflight", *args, "--json"])
    return rc, json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_all_pass_with_a_centred_stick_and_a_parked_bridge(tmp_path, capsys, bridge):
    from io_devices.sdl import init_pygame
    from io_devices.sdl_virtual import VirtualJoystick

    init_pygame()
    with VirtualJoystick(axes=2) as vj:
        vj.set_axis(0, 0.0)
        rc, res = _run(capsys, "--config", str(_cfg(tmp_path, bridge)), "--joystick",
                       str(vj.device_index), "--data", str(tmp_path / "DATA"), "--skip",
                       "display", "--skip", "priority")
        assert rc == 0 and res["ok"], res
        assert set(res["checks"]) == {"stick", "centre", "bridge", "disk"}
        assert "PARKED" in res["checks"]["bridge"]["detail"]
        vj.set_axis(0, 0.6)  # the stick is held off centre: refused, with the value
        rc, res = _run(capsys, "--config", str(_cfg(tmp_path, bridge)), "--joystick",
                       str(vj.device_index), "--skip", "display", "--skip", "priority")
        assert rc == 1 and not res["checks"]["centre"]["ok"]
        assert "+0.6" in res["checks"]["centre"]["detail"]
        # a stick calibrated to rest at +0.2 (input.axis_centre) passes there, not at 0
        lab = _cfg(tmp_path, bridge)
        lab.write_text(lab.read_text() + "input: {axis_centre: 0.2}\n")
        for at, ok in ((0.2, True), (0.0, False)):
            vj.set_axis(0, at)
            rc, res = _run(capsys, "--config", str(lab), "--joystick", str(vj.device_index),
                           "--skip", "display", "--skip", "priority", "--skip", "bridge",
                           "--data", str(tmp_path / "DATA"))
            assert res["checks"]["centre"]["ok"] is ok, res


def test_each_missing_part_fails_with_what_was_looked_for(tmp_path, capsys):
    proto = tmp_path / "huge.yaml"
    proto.write_text("training: {max_runs: 10000000}\n")
    cfg = _cfg(tmp_path, f"tcp://127.0.0.1:{free_port()}")  # nobody answers there
    rc, res = _run(capsys, "--config", str(cfg), "--joystick", "7", "--protocol", str(proto),
                   "--data", str(tmp_path))
    c = res["checks"]
    assert rc == 1 and not res["ok"]
    assert not c["stick"]["ok"] and "joystick 7 not found" in c["stick"]["detail"]
    assert not c["bridge"]["ok"] and "no answer" in c["bridge"]["detail"]
    assert not c["disk"]["ok"] and "10000010 runs" in c["disk"]["detail"]
    assert not c["display"]["ok"] and "dummy" in c["display"]["detail"]  # shows nothing


def test_the_text_is_one_line_per_check(tmp_path, capsys):
    assert main(["preflight", "--skip", "bridge", "--skip", "display", "--skip", "priority",
                 "--joystick", "5", "--data", str(tmp_path)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[:2] for line in out[:-1]] == [
        ["FAIL", "stick"], ["FAIL", "centre"], ["ok", "disk"], ["skip", "priority"],
        ["skip", "bridge"], ["skip", "display"]]
    assert out[-1].startswith("preflight: ") and "FAILED" in out[-1]
