"""``lrsim run`` end to end under the dummy video driver: the whole loop with the scene."""

from __future__ import annotations

import json
import os
import subprocess
import sys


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
    assert t["render_frames"] >= 75  # every tick, or every other if drawing did not fit
    assert t["draw_every"] in (1, 2) and t["render_p99_ms"] > 0
    assert t["window"] == [640, 360] and t["scene"] == "outside"
    files = sorted(os.listdir(shots))
    assert files == ["outside_t000.50.png", "outside_t001.20.png"]
    for f in files:
        assert (shots / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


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
    """The real outside scene plus 5 ms of extra work per frame: a display too slow for
    100 Hz (sleep never returns early, so the median is surely above the 4 ms budget)."""

    name = "slow"

    def __init__(self, cfg) -> None:
        from scenes import make_scene

        self.inner = make_scene("outside", cfg, 320, 180)

    def draw(self, canvas, state) -> None:
        import time

        self.inner.draw(canvas, state)
        time.sleep(0.005)


def test_display_drops_to_every_other_tick_when_drawing_does_not_fit(cfg):
    from app.commands.run import fly_run, open_window
    from pilot_models.model_pilot import ModelPilot

    c = cfg.replace(**{"display.score_seconds": 0.0, "display.width": 320, "display.height": 180})
    w = open_window(c)
    try:
        out = fly_run(c, ModelPilot(c), w, scene=SlowScene(c), duration_s=1.6)
        fixed = fly_run(c.replace(**{"display.draw_every": 2}), ModelPilot(c), w, duration_s=0.5)
    finally:
        w.close()
    t = out.timing
    assert out.complete and t["draw_every"] == 2 and t["draw_every_switched_at_tick"] == 99
    assert t["render_frames"] == 100 + 30  # ticks 0-99, then the even ticks 100-158
    assert fixed.timing["draw_every"] == 2 and fixed.timing["render_frames"] == 25
