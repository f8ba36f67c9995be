"""The display beside the loop, in a real X11 window (Xvfb): the loop ticks on its own
thread and hands frames over, the window's thread presents the newest and records every
flip; and what a real-time run asks of the OS (``app.clock.RealTime``) is in its record and
given back. No timed assertions: what is checked is what was recorded, and its order."""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = str(Path(__file__).resolve().parents[2])


def lrsim(args: list[str], env: dict, tmp_path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app", *args], capture_output=True, text=True,
                          cwd=tmp_path, env=dict(os.environ, PYTHONPATH=ROOT, **env),
                          timeout=180)


def test_the_display_thread_presents_frames_in_a_real_x_window(xvfb, tmp_path):
    """``lrsim run`` in an X11 window: every tick handed over, frames presented (at most
    one per tick), their ages and stick-to-flip times recorded in order (each flip's
    stick-to-flip time is its frame's age plus the tick's own time before the handover), the
    same figures in the run file's footer, and a screenshot that is, pixel for pixel, the
    scene drawn from the recorded frame of its tick. The recording replays bit for bit."""
    cfg = tmp_path / "lab.yaml"
    cfg.write_text("display: {score_seconds: 0.0, width: 640, height: 360}\n")
    rec = tmp_path / "run.lrrun"
    p = lrsim(["run", "--input", "model", "--duration", "2", "--config", str(cfg), "--record",
               str(rec), "--screenshots", str(tmp_path / "shots"), "--screenshot-at", "1.2",
               "--json"], xvfb, tmp_path)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    t = out["timing"]
    assert out["complete"] and t["window"] == [640, 360] and t["frames_handed"] == 200
    assert 0 < t["frames_presented"] == t["render_frames"] <= 200
    ages = [t[f"frame_age_{q}_ms"] for q in ("p50", "p99", "max")]
    flips = [t[f"input_to_flip_{q}_ms"] for q in ("p50", "p99", "max")]
    assert all(np.isfinite(ages + flips)) and 0 < ages[0] <= ages[1] <= ages[2]
    assert all(f >= a for f, a in zip(flips, ages))
    assert ages[2] < 2000.0  # younger than the run itself
    assert t["frames_presented_per_s"] == pytest.approx(t["frames_presented"] / 2.0)
    from sessions.runfile import read_run

    data = read_run(rec)
    foot = data.footer["timing"]
    for k in ("frames_presented", "frame_age_p50_ms", "frame_age_p99_ms",
              "input_to_flip_p99_ms", "verdict"):
        assert foot[k] == t[k]
    # the screenshot of tick 120 is the scene of the recorded frame 120
    import pygame

    from io_devices.sdl import init_pygame
    from plant.timeline import Timeline
    from scenes import make_scene
    from scenes.canvas import SurfaceCanvas
    from scenes.state import SceneState

    init_pygame()
    shot = pygame.surfarray.array3d(pygame.image.load(str(tmp_path / "shots" /
                                                          "outside_t001.20.png")))
    surf = pygame.Surface((640, 360), depth=32)
    tl = Timeline.from_config(data.config, 2.0)
    make_scene("outside", data.config).draw(
        SurfaceCanvas(surf), SceneState.from_frame(data.frames()[120], tl.countdown(1.2)))
    np.testing.assert_array_equal(shot, pygame.surfarray.array3d(surf))
    v = lrsim(["replay", str(rec), "--verify"], {}, tmp_path)
    assert v.returncode == 0, v.stdout + v.stderr


def test_esc_in_the_x_window_stops_the_run(xvfb, tmp_path):
    """Esc in the real window's event queue (posted by the window's thread right after it
    flipped tick 50) ends the run as stopped by the operator: the loop's thread drains the
    queue at its next tick and hears it."""
    code = (
        "import pygame, threading\n"
        "from app import display\n"
        "from app.cli import main\n"
        "orig = display.DisplaySink.present\n"
        "def present(self, item):\n"
        "    orig(self, item)\n"
        "    if item[1] == 50:\n"
        "        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE,"
        " mod=0))\n"
        "display.DisplaySink.present = present\n"
        "raise SystemExit(main(['run', '--input', 'model', '--duration', '3', '--config', "
        "'lab.yaml', '--json']))\n"
    )
    (tmp_path / "lab.yaml").write_text("display: {score_seconds: 0.0, width: 320, height: 180}\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=tmp_path, env=dict(os.environ, PYTHONPATH=ROOT, **xvfb), timeout=180)
    assert p.returncode == 1, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["reason"] == "stopped by operator" and 50 < out["ticks"] < 300


class GcLog:
    """What the collector was doing at every tick."""

    def __init__(self) -> None:
        self.seen: set[tuple[bool, bool]] = set()

    def start(self, run):
        pass

    def on_event(self, k, name, data):
        pass

    def on_frame(self, k, frame):
        self.seen.add((gc.isenabled(), gc.get_freeze_count() > 0))

    def on_block(self, k0, rows):
        pass

    def stats(self):
        return {}

    def close(self, outcome):
        pass


def test_a_real_time_run_freezes_the_collector_and_gives_it_back(cfg):
    from app.clock import WallClock
    from app.loop import run
    from pilot_models.model_pilot import ModelPilot

    assert gc.isenabled()
    log = GcLog()
    out = run(cfg, WallClock(cfg.timing.rate_hz, realtime_priority=0), ModelPilot(cfg), [log],
              duration_s=0.1)
    assert out.complete and log.seen == {(False, True)}  # disabled and frozen at every tick
    assert gc.isenabled() and gc.get_freeze_count() == 0
    t = out.timing
    assert t["gc"] == "frozen and disabled" and t["priority"] == "normal"
    assert t["memory_lock"] == "not asked"


#: No CAP_SYS_NICE and no CAP_IPC_LOCK, RLIMIT_RTPRIO 0 and RLIMIT_MEMLOCK 64 KiB: an
#: unprivileged lab account, whatever this machine grants.
DROP = """
import ctypes, os, resource
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
resource.setrlimit(resource.RLIMIT_MEMLOCK, (65536, 65536))
class _Hdr(ctypes.Structure):
    _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]
class _Data(ctypes.Structure):
    _fields_ = [("effective", ctypes.c_uint32), ("permitted", ctypes.c_uint32),
                ("inheritable", ctypes.c_uint32)]
_libc = ctypes.CDLL(None, use_errno=True)
_hdr, _data = _Hdr(0x20080522, 0), (_Data * 2)()
assert _libc.capget(ctypes.byref(_hdr), _data) == 0, ctypes.get_errno()
for _f in ("effective", "permitted", "inheritable"):
    setattr(_data[0], _f, getattr(_data[0], _f) & ~((1 << 23) | (1 << 14)))
assert _libc.capset(ctypes.byref(_hdr), _data) == 0, ctypes.get_errno()
import json
from app.config import load_config
from app.runs import RunSpec, fly
cfg = load_config()
outs = [fly(RunSpec(cfg, input="model", duration_s=0.1, realtime=True)).timing
        for _ in range(2)]
print(json.dumps([{k: t[k] for k in ("priority", "memory_lock", "gc")} for t in outs]))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux scheduling")
def test_refused_real_time_is_one_warning_and_in_every_record():
    """Real time is the default (timing.rt_priority 10): where the OS refuses it, the runs
    go on at normal priority, each record says what it got, and stderr has one line."""
    p = subprocess.run([sys.executable, "-c", DROP], capture_output=True, text=True,
                       cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT), timeout=120)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout.strip().splitlines()[-1])
    for g in got:
        assert g["priority"] == "normal (real-time priority refused)"
        assert g["memory_lock"].startswith("refused (") and g["gc"] == "frozen and disabled"
    warn = [ln for ln in p.stderr.splitlines() if ln.startswith("lrsim: warning:")]
    assert len(warn) == 1, p.stderr
    assert "SCHED_FIFO 10 refused" in warn[0] and "memory lock refused" in warn[0]
