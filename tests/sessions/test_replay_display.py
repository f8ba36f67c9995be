"""``lrsim replay FILE``: a recorded run shown in the scene with a time bar, under the SDL
dummy video driver: the time bar's geometry from a draw-call log, its pixels in the
screenshots of a replay at --speed 20, Esc, a torn file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.cli import main as cli
from app.clock import SimClock
from app.display import time_bar
from app.loop import SinkBase, run
from app.runs import Rig, RunSpec, fly, open_window, watch_config
from pilot_models.model_pilot import ModelPilot
from scenes import timebar
from scenes.canvas import RecordingCanvas
from scenes.state import SceneState
from sessions.recorder import Recorder
from sessions.runfile import read_run

W, H = 640, 360


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, cfg):
    """A 3 s RLFF run with both onsets inside it (at 1.0 s and 2.0 s), recorded."""
    c = cfg.replace(**{"target.onsets_s": (1.0, 2.0), "target.countdown_s": 0.5,
                       "timing.measurement_start_s": 0.5})
    path = tmp_path_factory.mktemp("replay") / "short.lrrun"
    run(c, SimClock(), ModelPilot(c), [Recorder(path)], seed=3, duration_s=3.0)
    return path


@pytest.fixture()
def lab_yaml(tmp_path):
    p = tmp_path / "lab.yaml"
    p.write_text(f"display: {{score_seconds: 0.0, width: {W}, height: {H}}}\n")
    return p


def test_time_bar_draw_log():
    bar = timebar.TimeBar(60.0, (10.0, 35.0), 5.0, recorded_s=48.0, speed=20.0)
    c = RecordingCanvas(W, H)
    bar.draw(c, SceneState(t=15.0, y=10.0, f_t=10.42))
    left, top, width, bh = bar.track(c)
    assert left == pytest.approx(0.03 * W) and top + bh == pytest.approx(H * (1 - 0.025))
    rects = {call[1]: call[2] for call in c.of("rect")}
    assert rects[timebar.TRACK] == (left, top, width, bh)
    assert rects[timebar.FILL] == pytest.approx((left, top, width * 15 / 60, bh))
    # the file ends at 48 s of a 60 s run: the rest is marked missing
    assert rects[timebar.MISSING] == pytest.approx((left + width * 0.8, top, width * 0.2, bh))
    marks = {call[1]: [] for call in c.of("line")}
    for call in c.of("line"):
        marks[call[1]].append(call[2][0])
    assert marks[timebar.ONSET] == pytest.approx([left + width / 6, left + width * 35 / 60])
    assert marks[timebar.WINDOW] == pytest.approx([left + width / 12])
    texts = [call[1] for call in c.of("text")]
    assert texts == ["15.00 / 60.00 s   x20", "e_y +0.42 m"]
    # the panel is drawn first, under everything else; nothing leaves the window
    assert c.calls[0][0] == "rect" and c.calls[0][1] == timebar.PANEL
    for kind, *rest in c.calls:
        if kind == "rect":
            x, y, w, h = rest[1]
            assert 0 <= x and x + w <= W and 0 <= y and y + h <= H
    # at real time no speed is shown; past the end the fill stops at the bar's end
    c2 = RecordingCanvas(W, H)
    timebar.TimeBar(60.0).draw(c2, SceneState(t=75.0, y=0.0, f_t=-0.5))
    assert [call[1] for call in c2.of("text")] == ["75.00 / 60.00 s", "e_y -0.50 m"]
    assert {call[1]: call[2] for call in c2.of("rect")}[timebar.FILL][2] == pytest.approx(width)


def test_time_bar_of_a_recording_uses_its_timeline(short_run, cfg):
    d = read_run(short_run)
    bar = time_bar(d, d.config, 5.0)
    assert bar.total_s == 3.0 and bar.onsets_s == (1.0, 2.0)
    assert bar.measurement_start_s == 0.5 and bar.recorded_s == 3.0 and bar.speed == 5.0


def _pixel(img, x: float, y: float):
    return tuple(img.get_at((int(round(x)), int(round(y)))))[:3]


@pytest.mark.parametrize("scene", ["outside", "schematic"])
def test_replay_at_speed_20_draws_the_time_bar_and_saves_screenshots(
    short_run, lab_yaml, tmp_path, capsys, scene
):
    import pygame

    shots = tmp_path / "shots"
    rc = cli(["replay", str(short_run), "--speed", "20", "--config", str(lab_yaml),
              "--scene", scene, "--screenshots", str(shots), "--screenshot-at", "0.75,2.5",
              "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and out["complete"] and out["reason"] == "completed"
    assert out["ticks"] == out["recorded_ticks"] == 300
    t = out["timing"]
    assert t["clock"] == "wall" and t["speed"] == 20.0 and t["ticks_timed"] == 300
    assert t["window"] == [W, H] and t["scene"] == scene
    # every 20th tick handed to the display (about 100 frames a second of wall time), plus
    # the two screenshot ticks (75, 250) and the last one (299): 15 + 3; it presents the
    # newest of them at the rate it can
    assert t["replay_draw_every_tick"] == 20 and t["frames_handed"] == 18
    assert 1 <= t["frames_presented"] == t["render_frames"] <= 18
    # ... which is far below a subject's display rule (quality.display_min_fps, 50 a
    # second) and is not judged by it: the verdict's reasons say so
    why = out["verdict_reasons"]
    assert any(r.startswith("display not judged: a replay at 20x real time") for r in why)
    assert not any("presented" in r for r in why), why
    # the replayed physics is the recorded one
    rec = read_run(short_run).footer["metrics"]
    assert out["rms_ey_m"] == rec["rms_ey_m"] and out["max_ey_m"] == rec["max_ey_m"]
    from sessions.outputs import MANIFEST  # lrsim's record of what it wrote there

    files = sorted(p.name for p in shots.iterdir() if p.name != MANIFEST)
    assert files == [f"{scene}_t000.75.png", f"{scene}_t002.50.png"]
    bar = timebar.TimeBar(3.0, (1.0, 2.0), 0.5)
    c = RecordingCanvas(W, H)
    left, top, width, bh = bar.track(c)
    mid = top + bh / 2
    for name, t_shot in zip(files, (0.75, 2.5)):
        img = pygame.image.load(str(shots / name))
        assert img.get_size() == (W, H)
        x_now = bar.x_of(c, t_shot)
        assert _pixel(img, left + 2, mid) == timebar.FILL
        assert _pixel(img, x_now - 3, mid) == timebar.FILL
        assert _pixel(img, x_now + 3, mid) == timebar.TRACK
        assert _pixel(img, bar.x_of(c, 1.0), mid) == timebar.ONSET
        assert _pixel(img, bar.x_of(c, 2.0), mid) == timebar.ONSET
        assert _pixel(img, left + width - 2, mid) == timebar.TRACK
        assert _pixel(img, left - 2, mid) == timebar.PANEL
        # above the panel the scene shows through (no panel colour)
        assert _pixel(img, W / 2, top - 0.1 * H) != timebar.PANEL
    check_replay_shots(short_run, lab_yaml, scene, shots, files, (75, 250), speed=20.0)


def check_replay_shots(run_file, lab_yaml, scene: str, shots, files, ticks, speed: float) -> None:
    """Each screenshot is, pixel for pixel, what the replay draws at its tick: the scene and
    the time bar of this recording (``Overlaid``, as ``display_sinks`` builds it) drawn from
    the recorded frame with its countdown, on a 32-bit surface like the window. For the
    outside view the circles are also where the projection puts them (red helicopter circle
    at its centre, white target circle above its centre): a shot of the wrong tick, a stale
    surface or a scene drawn from another state cannot pass."""
    import pygame

    from app.config import load_config
    from io_devices.sdl import init_pygame
    from plant import channels as ch
    from plant.timeline import Timeline
    from scenes import make_scene, outside
    from scenes.canvas import SurfaceCanvas
    from scenes.timebar import Overlaid
    from sessions.replay import replay_duration_s

    init_pygame()
    d = read_run(run_file)
    wcfg = watch_config(d, load_config(lab_yaml).replace(**{"display.scene": scene}))
    tl = Timeline.from_config(wcfg, replay_duration_s(d))
    frames = d.frames()
    base = make_scene(scene, wcfg, W, H)
    drawn = Overlaid(base, time_bar(d, wcfg, speed))
    for name, k in zip(files, ticks):
        shot = pygame.image.load(str(shots / name))
        state = SceneState.from_frame(frames[k], tl.countdown(frames[k][ch.T]))
        assert state.t == pytest.approx(k / 100)
        surf = pygame.Surface((W, H), depth=32)
        drawn.draw(SurfaceCanvas(surf), state)
        np.testing.assert_array_equal(pygame.surfarray.array3d(shot),
                                      pygame.surfarray.array3d(surf), err_msg=name)
        if scene == "outside":
            (hx, hy), _ = base.circle_screen(state.y, state, base.course.heli_radius_m)
            (tx, ty), rt = base.circle_screen(state.f_t, state, base.course.target_radius_m)
            assert _pixel(shot, hx, hy) == outside.HELI
            assert _pixel(shot, tx, ty - 0.8 * rt) == outside.TARGET


class EscAt(SinkBase):
    """Presses Esc (a real SDL key event) at tick ``k``."""

    def __init__(self, k: int) -> None:
        self.k = k

    def on_frame(self, k, frame):
        if k == self.k:
            import pygame

            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0))


def test_esc_stops_the_replay(short_run, cfg):
    d = read_run(short_run)
    local = cfg.replace(**{"display.width": W, "display.height": H,
                           "display.score_seconds": 0.0})
    wcfg = watch_config(d, local)
    assert wcfg.target == d.config.target and wcfg.display == local.display
    spec = RunSpec(wcfg, input="replay", replay=d, realtime=True, speed=10.0, window=True,
                   time_bar=True)
    with Rig(window=open_window(wcfg)) as rig:
        out = fly(spec, rig, sinks=[EscAt(40)])
    # Esc is pressed after the display sink drew and pumped tick 40; at x10 it draws (and
    # pumps) every 10th tick, so it hears Esc at tick 50 and the run stops there
    assert not out.complete and out.reason == "stopped by operator" and out.ticks == 50


def test_esc_exits_0_and_a_torn_file_ends_early(short_run, lab_yaml, tmp_path, capsys):
    import pygame

    from io_devices.sdl import init_pygame

    init_pygame()
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0))
    assert cli(["replay", str(short_run), "--config", str(lab_yaml), "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["reason"] == "stopped by operator" and out["ticks"] == 0  # heard at tick 0
    # half a file: the replay plays what is on disk, then ends with "end of recording"
    raw = short_run.read_bytes()
    torn = tmp_path / "torn.lrrun"
    torn.write_bytes(raw[: len(raw) // 2])
    n = read_run(torn).n_ticks
    assert 0 < n < 300
    assert cli(["replay", str(torn), "--speed", "50", "--config", str(lab_yaml),
                "--json"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out.strip().splitlines()[-1])
    assert out["reason"] == "end of recording" and out["ticks"] == n
    assert "incomplete" in cap.err or "ends" in cap.err


def test_bad_speed_and_verify_with_motion_are_usage_errors(short_run, capsys):
    assert cli(["replay", str(short_run), "--speed", "0"]) == 2
    assert cli(["replay", str(short_run), "--verify", "--motion"]) == 2
    err = capsys.readouterr().err
    assert "--speed 0.0" in err and "--motion: not with --verify" in err
    assert np.isfinite(read_run(short_run).channels["stick"]).all()
