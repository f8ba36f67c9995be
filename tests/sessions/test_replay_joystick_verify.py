"""replay --verify on a run flown with a real SDL device: an SDL virtual joystick moved
during a lab run (``app.runs.fly``: wall clock, window, display sink) and recorded; the file
verifies bit for bit, and fails at the tick where a sample was altered."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.cli import main as cli
from app.loop import SinkBase
from app.runs import Rig, RunSpec, fly, open_window, verify
from io_devices.joystick import JoystickSource
from io_devices.sdl_virtual import VirtualJoystick, axis_to_raw
from sessions.recorder import Recorder
from sessions.runfile import read_run

DEG17 = math.radians(17.0)
#: (tick, axis value): the stick moved during the run, full travel included (clamped)
MOVES = ((10, 0.3), (40, -0.8), (70, 1.0), (95, -0.25), (120, 0.6))


class Mover(SinkBase):
    """Moves the virtual stick at the given ticks (SDL reports it at the next pump)."""

    def __init__(self, stick: VirtualJoystick) -> None:
        self.stick = stick

    def on_frame(self, k, frame):
        for kk, v in MOVES:
            if k == kk:
                self.stick.set_axis(0, v)


@pytest.fixture(scope="module")
def joystick_run(tmp_path_factory, cfg):
    lab = cfg.replace(**{"display.score_seconds": 0.0, "display.width": 320,
                         "display.height": 180})
    path = tmp_path_factory.mktemp("js") / "joystick.lrrun"
    stick = VirtualJoystick(axes=2, buttons=2)
    window = open_window(lab)
    try:
        stick.set_axis(0, 0.0)
        src = JoystickSource(lab, index=stick.device_index, axis=0)
        spec = RunSpec(lab, input="joystick", realtime=True, window=True, duration_s=1.5)
        out = fly(spec, Rig(window=window), source=src, sinks=[Mover(stick), Recorder(path)])
    finally:
        window.close()
        stick.detach()
    assert out.complete and out.ticks == 150
    return path


def test_joystick_run_verifies(joystick_run, capsys):
    d = read_run(joystick_run)
    assert d.complete and d.run["input"] == "joystick" and d.n_ticks == 150
    # the stick really moved: each recorded value is one of the axis positions set
    levels = {0.0} | {axis_to_raw(v) / 32767 * DEG17 for _, v in MOVES}
    levels = {min(DEG17, max(-DEG17, x)) for x in levels}
    s = d.channels["stick"]
    assert all(min(abs(x - lv) for lv in levels) < 1e-12 for x in s)
    assert len(np.unique(s)) == len(MOVES) + 1 and s.max() == DEG17
    res = verify(joystick_run)
    assert res.ok and res.modes == ["stick"] and res.ticks == 150 and res.first is None
    assert cli(["replay", str(joystick_run), "--verify"]) == 0
    assert "150 ticks bit-identical (stick re-simulation)" in capsys.readouterr().out


def test_altered_joystick_run_fails_at_the_tick(joystick_run, tmp_path, capsys):
    d = read_run(joystick_run)
    k = 101
    raw = bytearray(joystick_run.read_bytes())
    i = raw.find(d.channels["y"][k].tobytes())
    assert i > 0
    raw[i + 1] ^= 0x04
    bad = tmp_path / "bad.lrrun"
    bad.write_bytes(bytes(raw))
    res = verify(bad)
    assert not res.ok and res.first.tick == k and res.first.channel == "y"
    assert cli(["replay", str(bad), "--verify"]) == 1
    assert f"DIFFERS at tick {k}, channel y" in capsys.readouterr().out
