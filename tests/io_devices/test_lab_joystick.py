"""The joystick path through a real SDL device: an SDL virtual joystick in this process,
whole runs in a window under the dummy video driver."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from app.errors import UsageError
from app.loop import SinkBase
from app.runs import Rig, RunSpec, open_window
from app.runs import fly as fly_run
from io_devices.joystick import JoystickSource, list_joysticks
from io_devices.sdl_virtual import VirtualJoystick, axis_to_raw
from plant import channels as ch

DEG17 = math.radians(17.0)


class Capture(SinkBase):
    """Keeps the stick of every tick; can run a callback at a chosen tick."""

    def __init__(self, at: int | None = None, action=None) -> None:
        self.at, self.action = at, action
        self.stick: list[float] = []

    def on_frame(self, k, frame):
        self.stick.append(float(frame[ch.STICK]))
        if k == self.at and self.action is not None:
            self.action()


@pytest.fixture()
def lab_cfg(cfg):
    return cfg.replace(
        **{"display.score_seconds": 0.0, "display.width": 320, "display.height": 180}
    )


@pytest.fixture()
def window(lab_cfg):
    w = open_window(lab_cfg)
    yield w
    w.close()


@pytest.fixture()
def stick():
    vj = VirtualJoystick(axes=2, buttons=2)
    yield vj
    vj.detach()


def fly(cfg, source, window, seconds=0.6, **kw):
    """A lab run (wall clock, the window) of ``source`` with a capture of its stick."""
    cap = kw.pop("capture", None) or Capture()
    spec = RunSpec(cfg, input=source.kind, realtime=True, window=True, duration_s=seconds, **kw)
    out = fly_run(spec, Rig(window=window), source=source, sinks=[cap])
    return out, np.array(cap.stick)


def test_virtual_stick_is_seen_by_pygame(stick):
    names = [d["name"] for d in list_joysticks()]
    assert len(names) >= 1
    d = list_joysticks()[stick.device_index]
    assert d["axes"] == 2 and d["buttons"] == 2


def test_half_deflection(lab_cfg, window, stick):
    stick.set_axis(0, 0.5)
    src = JoystickSource(lab_cfg, index=stick.device_index, axis=0)
    out, s = fly(lab_cfg, src, window)
    assert out.complete and out.ticks == 60
    expected = axis_to_raw(0.5) / 32767 * DEG17
    assert np.allclose(s, expected, rtol=0, atol=1e-4 * DEG17)
    assert abs(expected - 0.5 * DEG17) < 1e-4


def test_full_deflection_clamped_at_17_deg(lab_cfg, window, stick):
    stick.set_axis(0, -1.0)  # SDL -32768: a hair beyond full travel
    src = JoystickSource(lab_cfg, index=stick.device_index, axis=0)
    out, s = fly(lab_cfg, src, window)
    assert out.complete
    assert np.all(s == -DEG17)
    stick.set_axis(0, 1.0)
    out, s = fly(lab_cfg, JoystickSource(lab_cfg, index=stick.device_index), window)
    assert np.allclose(s, DEG17, atol=1e-12)


def test_inversion_and_second_axis(lab_cfg, window, stick):
    stick.set_axis(1, 0.5)
    stick.set_axis(0, -0.25)
    src = JoystickSource(lab_cfg, index=stick.device_index, axis=1, invert=True)
    out, s = fly(lab_cfg, src, window)
    assert out.complete
    assert np.allclose(s, -axis_to_raw(0.5) / 32767 * DEG17, atol=1e-9)
    assert src.describe()["invert"] is True and src.describe()["axis"] == 1


def test_axis_moved_mid_run(lab_cfg, window, stick):
    stick.set_axis(0, 0.0)
    src = JoystickSource(lab_cfg, index=stick.device_index)
    cap = Capture(at=20, action=lambda: stick.set_axis(0, 0.75))
    out, s = fly(lab_cfg, src, window, capture=cap)
    assert out.complete
    assert np.all(s[:21] == 0.0)  # the pump after tick 21's draw brings the new value
    assert np.allclose(s[25:], axis_to_raw(0.75) / 32767 * DEG17, atol=1e-9)


def test_unplug_mid_run_aborts_and_replug_works(lab_cfg, window, stick):
    stick.set_axis(0, 0.5)
    src = JoystickSource(lab_cfg, index=stick.device_index)
    cap = Capture(at=15, action=stick.detach)
    spec = RunSpec(lab_cfg, input="joystick", realtime=True, window=True, duration_s=1.0)
    out = fly_run(spec, Rig(window=window), source=src, sinks=[cap])
    assert not out.complete
    assert out.reason == "joystick lost"
    assert 15 < out.ticks < 20
    with pytest.raises(UsageError, match="no joystick"):
        JoystickSource(lab_cfg, index=0)
    replug = VirtualJoystick(axes=2, buttons=2)
    try:
        replug.set_axis(0, -0.5)
        src2 = JoystickSource(lab_cfg, index=replug.device_index)
        out2, s2 = fly(lab_cfg, src2, window)
        assert out2.complete
        assert np.allclose(s2, -0.5 * DEG17, atol=1e-4 * DEG17)
    finally:
        replug.detach()


def test_bad_axis_is_a_usage_error(lab_cfg, stick):
    with pytest.raises(UsageError, match="--axis 5: joystick .* has 2 axes"):
        JoystickSource(lab_cfg, index=stick.device_index, axis=5)


def test_cli_run_with_virtual_stick(stick, capsys, tmp_path):
    """The whole ``lrsim run --input joystick`` command, in this process (a virtual stick
    belongs to the process that made it)."""
    import json

    from app.cli import main

    stick.set_axis(0, 0.25)
    cfgfile = tmp_path / "lab.yaml"
    cfgfile.write_text("display: {score_seconds: 0.0, width: 320, height: 180}\n")
    rc = main(
        [
            "run",
            "--input",
            "joystick",
            "--joystick",
            str(stick.device_index),
            "--duration",
            "0.5",
            "--config",
            str(cfgfile),
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and out["complete"] and out["ticks"] == 50
    assert out["input"]["input"] == "joystick" and out["input"]["axis"] == 0
    assert out["timing"]["clock"] == "wall" and out["timing"]["render_frames"] >= 25


def test_no_joystick_exits_2_with_message(tmp_path):
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", PYTHONPATH=os.getcwd())
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "app",
            "run",
            "--input",
            "joystick",
            "--joystick",
            "3",
            "--duration",
            "1",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert p.returncode == 2
    assert "no joystick 3" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) <= 2


def test_escape_stops_a_joystick_run_whichever_pump_takes_it(lab_cfg, window, stick):
    """The joystick source pumps SDL right before it reads the axis, so an Esc pressed
    during a tick is usually taken by that pump, not by the display's: it must still stop
    the run at once."""
    import pygame

    def press_escape():
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0))

    src = JoystickSource(lab_cfg, index=stick.device_index, axis=0)
    out, s = fly(lab_cfg, src, window, seconds=0.5, capture=Capture(at=10, action=press_escape))
    assert not out.complete and out.reason == "stopped by operator"
    assert out.ticks == 11  # posted after tick 10's frame; tick 11 is stopped as it draws
