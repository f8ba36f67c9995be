"""``lrsim run`` end to end under the dummy video driver: the whole loop with the scene."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest


def test_scripted_model_run_with_scene_and_screenshots(tmp_path):
    cfgfile = tmp_path / "lab.yaml"
    cfgfile.write_text("display: {score_seconds: 0.2, width: 640, height: 360}\n")
    shots = tmp_path / "shots"
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", PYTHONPATH=os.getcwd())
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "app",
            "run",
            "--input",
            "model",
            "--pilot",
            "FB",
            "--duration",
            "1.5",
            "--config",
            str(cfgfile),
            "--screenshots",
            str(shots),
            "--screenshot-at",
            "0.5,1.2",
            "--record",
            str(tmp_path / "run.lrrun"),
            "--json",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["complete"] and out["ticks"] == 150 and out["reason"] == "completed"
    assert out["input"] == {"input": "model", "pilot": "FB", "remnant": True, "seed": 0}
    t = out["timing"]
    assert t["clock"] == "wall" and t["ticks_timed"] == 150
    # every tick handed to the display, which presents the newest at the rate it can
    assert t["frames_handed"] == 150 and 1 <= t["frames_presented"] <= 150
    assert t["draw_every"] == 1 and t["render_p99_ms"] > 0
    assert 0 < t["frame_age_p50_ms"] <= t["frame_age_p99_ms"] <= t["frame_age_max_ms"]
    assert t["window"] == [640, 360] and t["scene"] == "outside"
    from sessions.outputs import MANIFEST  # lrsim's record of what it wrote there

    files = sorted(f for f in os.listdir(shots) if f != MANIFEST)
    assert files == ["outside_t000.50.png", "outside_t001.20.png"]
    # each screenshot is, pixel for pixel, the scene drawn from the recorded frame of its
    # tick (the picture the subject saw at that moment)
    import numpy as np
    import pygame

    from app.config import load_config
    from io_devices.sdl import init_pygame
    from plant.timeline import Timeline
    from scenes import make_scene
    from scenes.canvas import SurfaceCanvas
    from scenes.state import SceneState
    from sessions.runfile import read_run

    init_pygame()
    frames = read_run(tmp_path / "run.lrrun").frames()
    cfg = load_config(cfgfile)
    tl = Timeline.from_config(cfg, 1.5)
    scene = make_scene("outside", cfg)
    for f, k in zip(files, (50, 120)):
        assert (shots / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        shot = pygame.surfarray.array3d(pygame.image.load(str(shots / f)))
        surf = pygame.Surface((640, 360), depth=32)
        scene.draw(SurfaceCanvas(surf), SceneState.from_frame(frames[k], tl.countdown(k / 100)))
        np.testing.assert_array_equal(shot, pygame.surfarray.array3d(surf))


def test_schematic_scene_in_process(capsys, tmp_path):
    from app.cli import main

    cfgfile = tmp_path / "lab.yaml"
    cfgfile.write_text("display: {score_seconds: 0.0, width: 320, height: 180}\n")
    rc = main(
        [
            "run",
            "--input",
            "keyboard",
            "--scene",
            "schematic",
            "--duration",
            "0.3",
            "--json",
            "--config",
            str(cfgfile),
        ]
    )
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and out["ticks"] == 30 and out["timing"]["scene"] == "schematic"
    assert out["input"]["input"] == "keyboard"


def test_pilot_needs_model_input():
    from app.cli import main

    assert main(["run", "--input", "mouse", "--pilot", "FB"]) == 2


def test_headless_realtime_reports_tick_timing(capsys):
    from app.cli import main

    rc = main(["headless", "--realtime", "--duration", "0.3", "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and out["ticks"] == 30
    assert out["timing"]["clock"] == "wall" and out["timing"]["ticks_timed"] == 30
    assert "render_frames" not in out["timing"]


def test_headless_realtime_never_imports_pygame():
    code = (
        "import sys; from app.cli import main; main(['headless', '--realtime', "
        "'--duration', '0.1']); assert 'pygame' not in sys.modules"
    )
    p = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=os.getcwd()),
        timeout=120,
    )
    assert p.returncode == 0, p.stderr


class SlowScene:
    """The real outside scene plus 20 ms of extra work per frame: a display too slow for
    100 Hz (sleep never returns early, so every frame takes more than 20 ms)."""

    name = "slow"

    def __init__(self, cfg) -> None:
        from scenes import make_scene

        self.inner = make_scene("outside", cfg, 320, 180)

    def draw(self, canvas, state) -> None:
        import time

        self.inner.draw(canvas, state)
        time.sleep(0.02)


class Presented:
    """Catches the display sink ``fly`` makes, to read its record of every flip."""

    def __init__(self, monkeypatch) -> None:
        import app.display as display

        self.sinks: list = []
        orig = display.DisplaySink.start

        def start(sink, run):
            self.sinks.append(sink)
            return orig(sink, run)

        monkeypatch.setattr(display.DisplaySink, "start", start)


def test_a_display_too_slow_for_every_tick_shows_the_newest_frames(cfg, monkeypatch):
    """The display runs beside the loop: a scene slower than a tick is not drawn for every
    tick (the loop hands every tick over and goes on), each flip shows a newer tick than
    the last, and each frame is older than the scene's own 20 ms. ``draw_every: 2`` hands
    over the even ticks only."""
    from app.runs import Rig, RunSpec, fly, open_window

    seen = Presented(monkeypatch)
    c = cfg.replace(**{"display.score_seconds": 0.0, "display.width": 320, "display.height": 180})
    lab = RunSpec(c, input="model", realtime=True, window=True)
    with Rig(window=open_window(c)) as rig:
        out = fly(replace(lab, duration_s=1.6), rig, scene=SlowScene(c))
        fixed = fly(replace(lab, config=c.replace(**{"display.draw_every": 2}), duration_s=0.5),
                    rig)
    t = out.timing
    assert out.complete and t["frames_handed"] == 160 and t["draw_every"] == 1
    ticks, ages = seen.sinks[0].presented()
    assert t["frames_presented"] == t["render_frames"] == ticks.size
    assert 1 <= ticks.size <= 1.62 / 0.02 + 1  # one frame per 20 ms of a 1.6 s run at most
    assert (np.diff(ticks) > 0).all() and 0 <= ticks[0] and ticks[-1] <= 159
    assert (ages > 0.02).all() and t["frame_age_p50_ms"] > 20.0
    assert t["render_p50_ms"] > 20.0
    assert t["frames_presented_per_s"] == pytest.approx(ticks.size / 1.6)
    f = fixed.timing
    assert f["draw_every"] == 2 and f["frames_handed"] == 25
    fticks, _ = seen.sinks[1].presented()
    assert fticks.size == f["frames_presented"] >= 1 and (fticks % 2 == 0).all()


def test_bench_render_measures_both_canvases_on_the_same_frames(capsys):
    from app.cli import main

    rc = main(["bench", "render", "--seconds", "0.5", "--repeats", "1", "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and out["frames"] == 50 and out["window"] == [1280, 720]
    assert out["bits_per_pixel"] == 32  # so the compiled fills were the ones timed
    for kind in ("compiled", "pygame"):
        m = out["median"][kind]
        assert 0 < m["p50_ms"] <= m["p99_ms"] <= m["max_ms"]
    assert out["pygame_over_compiled"]["p99_ms"] == pytest.approx(
        out["median"]["pygame"]["p99_ms"] / out["median"]["compiled"]["p99_ms"]
    )
    assert main(["bench", "render", "--repeats", "0"]) == 2


def test_a_run_refused_at_the_trigger_screen_leaves_no_source_listening(tmp_path, capsys):
    """Esc at the "press the trigger" screen: nothing is flown, exit 1, and the keyboard
    source made before the window stops listening to the event pump (an in-process caller
    flying the next run must not have a stale source hearing its keys)."""
    import pygame

    from app.cli import main
    from io_devices.sdl import PUMP, init_pygame

    cfgfile = tmp_path / "lab.yaml"
    cfgfile.write_text("display: {score_seconds: 0.0, width: 320, height: 180}\n")
    init_pygame()
    pygame.event.clear()
    before = list(PUMP._listeners)
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0))
    rc = main(["run", "--input", "keyboard", "--wait-start", "--config", str(cfgfile)])
    assert rc == 1 and "stopped by operator before the start" in capsys.readouterr().out
    assert PUMP._listeners == before
