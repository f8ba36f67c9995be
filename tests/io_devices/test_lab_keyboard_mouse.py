"""``lrsim run --input keyboard`` / ``--input mouse`` end to end: whole recorded runs in this
process under the dummy video driver, driven by real SDL events posted at known ticks, the
recorded stick checked against the ramp (or the mouse mapping) in closed form.

When a test sink posts an event at tick k (after the display sink has pumped for tick k),
the display's pump of tick k+1 drains it and the source reads it at tick k+2 (``LAG``).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import app.runs as runs
from app.cli import main
from app.loop import SinkBase
from io_devices.sdl import init_pygame
from plant import channels as ch
from sessions.runfile import read_run

DEG17 = math.radians(17.0)
DT = 0.01
LAG = 2  # an event posted at tick k moves the stick from tick k + LAG
SCANCODE = {"K_LEFT": 80, "K_RIGHT": 79}  # SDL_SCANCODE_LEFT / _RIGHT


def key(down: bool, name: str):
    """A real SDL key event, as a key press or release delivers it."""
    pg = init_pygame()
    return pg.event.Event(
        pg.KEYDOWN if down else pg.KEYUP,
        key=getattr(pg, name),
        mod=0,
        unicode="",
        scancode=SCANCODE[name],
        window=None,
    )


def focus_lost():
    pg = init_pygame()
    return pg.event.Event(pg.WINDOWFOCUSLOST, window=None)


def focus_gained():
    pg = init_pygame()
    return pg.event.Event(pg.WINDOWFOCUSGAINED, window=None)


def motion(x: int, y: int = 90):
    pg = init_pygame()
    return pg.event.Event(
        pg.MOUSEMOTION, pos=(x, y), rel=(0, 0), buttons=(0, 0, 0), touch=False, window=None
    )


class PostAt(SinkBase):
    """Posts the given events into SDL's queue at the end of the given ticks."""

    def __init__(self, script: dict[int, list]) -> None:
        self.script = script

    def on_frame(self, k: int, frame: np.ndarray) -> None:
        pg = init_pygame()
        for e in self.script.get(k, ()):
            pg.event.post(e)


def lrsim_run(monkeypatch, tmp_path, args: list[str], script: dict[int, list], config: str):
    """``lrsim run ARGS --record F --json`` in this process, with ``script`` posted at its
    ticks (one extra sink after the display and the recorder); returns (JSON, stick)."""
    orig = runs.fly

    def fly(*a, sinks=(), **kw):
        return orig(*a, sinks=[*sinks, PostAt(script)], **kw)

    monkeypatch.setattr(runs, "fly", fly)
    cfgfile = tmp_path / "lab.yaml"
    cfgfile.write_text(config)
    rec = tmp_path / "run.lrrun"
    rc = main(["run", *args, "--config", str(cfgfile), "--record", str(rec), "--json"])
    assert rc == 0
    return rec, read_run(rec).frames()[:, ch.STICK]


@pytest.fixture()
def quiet_queue():
    """No events left over from other tests in SDL's queue."""
    init_pygame().event.clear()


WINDOW = "display: {score_seconds: 0.0, width: 320, height: 180}\n"


def out_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_arrow_keys_ramp_at_the_configured_rate(monkeypatch, tmp_path, capsys, quiet_queue):
    rate = 2.5  # not the default 2.0: a source ignoring input.keyboard_rate_per_s fails
    s = rate * DT  # 0.025 axis units per tick: 40 ticks from centre to full
    script = {
        9: [key(True, "K_RIGHT")],
        59: [key(False, "K_RIGHT")],
        79: [key(True, "K_LEFT")],  # while still coming back: the ramp goes on through 0
    }
    _, stick = lrsim_run(
        monkeypatch,
        tmp_path,
        ["--input", "keyboard", "--duration", "1.2"],
        script,
        WINDOW + f"input: {{keyboard_rate_per_s: {rate}}}\n",
    )
    out = out_json(capsys)
    assert out["complete"] and out["ticks"] == 120 and stick.size == 120
    assert out["input"] == {"input": "keyboard", "rate_per_s": rate, "invert": False}
    k = np.arange(120)
    on, off, left = 9 + LAG, 59 + LAG, 79 + LAG  # first ticks that read the new keys
    axis = np.select(
        [k < on, k < off, k < left, k >= left],
        [
            0.0,
            np.minimum(1.0, s * (k - on + 1)),  # up to full right (tick 50), then held
            1.0 - s * (k - off + 1),  # spring back: 0.5 at tick 80
            (1.0 - s * (left - off)) - s * (k - left + 1),  # on to the left, -0.475 at 119
        ],
    )
    np.testing.assert_allclose(stick, axis * DEG17, rtol=0, atol=1e-12)
    assert stick[on + 39] == pytest.approx(DEG17) and stick[on + 38] < DEG17
    assert stick[119] == pytest.approx(-0.475 * DEG17)


def test_focus_loss_releases_a_held_key(monkeypatch, tmp_path, capsys, quiet_queue):
    """The window loses focus with the right arrow held and no key-up comes (another window
    has the keyboard): the stick springs back; with focus back, the left arrow alone moves
    it left (a right arrow still held would cancel it to zero). input.invert mirrors all."""
    s = 2.0 * DT
    script = {
        4: [key(True, "K_RIGHT")],
        29: [focus_lost()],
        58: [focus_gained()],
        59: [key(True, "K_LEFT")],
    }
    _, stick = lrsim_run(
        monkeypatch,
        tmp_path,
        ["--input", "keyboard", "--duration", "1.0"],
        script,
        WINDOW + "input: {invert: true}\n",
    )
    assert out_json(capsys)["complete"] and stick.size == 100
    k = np.arange(100)
    on, lost, left = 4 + LAG, 29 + LAG, 59 + LAG
    peak = s * (lost - on)  # 0.5
    axis = np.select(
        [k < on, k < lost, k < left, k >= left],
        [
            0.0,
            s * (k - on + 1),
            np.maximum(0.0, peak - s * (k - lost + 1)),  # centre again at tick 55
            -s * (k - left + 1),  # -0.78 at tick 99
        ],
    )
    np.testing.assert_allclose(stick, -axis * DEG17, rtol=0, atol=1e-12)
    assert stick[99] == pytest.approx(0.78 * DEG17)  # inverted: the left arrow is +


def test_key_held_as_the_run_starts(monkeypatch, tmp_path, capsys, quiet_queue):
    """``--wait-start``: the subject starts the run by pressing the right arrow and holds it;
    the trigger screen drains that key-down, and the source has heard it: the ramp starts
    at tick 0."""
    s = 2.0 * DT
    init_pygame().event.post(key(True, "K_RIGHT"))
    _, stick = lrsim_run(
        monkeypatch,
        tmp_path,
        ["--input", "keyboard", "--duration", "0.5", "--wait-start"],
        {19: [key(False, "K_RIGHT")]},
        WINDOW,
    )
    assert out_json(capsys)["complete"] and stick.size == 50
    k = np.arange(50)
    off = 19 + LAG
    axis = np.where(k < off, s * (k + 1), np.maximum(0.0, s * off - s * (k - off + 1)))
    np.testing.assert_allclose(stick, axis * DEG17, rtol=0, atol=1e-12)
    assert stick[0] == pytest.approx(s * DEG17) and np.all(stick[off + 21 :] == 0.0)


def test_key_held_before_the_source_listens(cfg, monkeypatch, quiet_queue):
    """A session makes the source after its trigger screen has drained the key-down: the
    source starts from the keys SDL holds down. Posted events cannot set SDL's key state, so
    ``key.get_pressed`` stands in for it: the right arrow is down until the tick its key-up
    is queued (as SDL updates its state when it queues the event)."""
    from app.runs import Rig, RunSpec, fly, open_window
    from io_devices.keyboard import KeyboardSource

    pg = init_pygame()
    c = cfg.replace(**{"display.score_seconds": 0.0, "display.width": 320, "display.height": 180})
    w = open_window(c)
    try:
        real = pg.key.get_pressed
        monkeypatch.setattr(pg.key, "get_pressed", lambda: _Pressed(real(), {pg.K_RIGHT}))
        src = KeyboardSource(c)
        rows = []

        class Keep(PostAt):
            def on_frame(self, k, frame):
                rows.append(float(frame[ch.STICK]))
                if k in self.script:
                    monkeypatch.setattr(pg.key, "get_pressed", real)
                super().on_frame(k, frame)

        spec = RunSpec(c, input="keyboard", realtime=True, window=True, duration_s=0.3)
        out = fly(spec, Rig(window=w), source=src, sinks=[Keep({9: [key(False, "K_RIGHT")]})])
    finally:
        w.close()
    assert out.complete
    s, off = 2.0 * DT, 9 + LAG
    k = np.arange(30)
    axis = np.where(k < off, s * (k + 1), np.maximum(0.0, s * off - s * (k - off + 1)))
    np.testing.assert_allclose(rows, axis * DEG17, rtol=0, atol=1e-12)


class _Pressed:
    """``key.get_pressed()`` with some keys held."""

    def __init__(self, real, held: set[int]) -> None:
        self.real, self.held = real, held

    def __getitem__(self, k: int) -> bool:
        return k in self.held or bool(self.real[k])


def mouse_axis(x, width: int) -> np.ndarray:
    """``plant.stick``'s mapping of a pointer x: -1 at the left edge, +1 at the right."""
    return np.clip(2.0 * np.asarray(x, dtype=float) / (width - 1) - 1.0, -1.0, 1.0)


@pytest.mark.parametrize("invert", [False, True])
def test_mouse_x_drives_the_stick(monkeypatch, tmp_path, capsys, quiet_queue, invert):
    xs = {9: 0, 29: 319, 49: 80, 69: -40}  # -40: a captured pointer beyond the left edge
    script = {k: [motion(x)] for k, x in xs.items()}
    script[79] = [motion(200), motion(240, 10)]  # two in one tick: the last one counts
    args = ["--input", "mouse", "--duration", "1.0"] + (["--invert"] if invert else [])
    _, stick = lrsim_run(monkeypatch, tmp_path, args, script, WINDOW)
    out = out_json(capsys)
    assert out["complete"] and stick.size == 100 and out["input"]["width"] == 320
    assert out["input"]["invert"] is invert  # the record says how the stick was read
    x = np.full(100, np.nan)  # pointer x the source reads at each tick (nan: none yet)
    for k0, xk in [*xs.items(), (79, 240)]:
        x[k0 + LAG :] = xk
    axis = np.where(np.isnan(x), 0.0, mouse_axis(np.nan_to_num(x), 320))
    np.testing.assert_allclose(stick, (-axis if invert else axis) * DEG17, rtol=0, atol=1e-12)
    assert np.all(stick[: 9 + LAG] == 0.0)  # centred until the pointer is seen
    assert stick[50 + LAG] == pytest.approx((-1) ** invert * (160 / 319 - 1) * DEG17)


def test_mouse_width_is_the_display_surfaces(monkeypatch, tmp_path, capsys, quiet_queue):
    """Fullscreen: the window is as wide as the screen, not ``display.width`` (320)."""
    script = {9: [motion(256)], 19: [motion(10_000)]}
    cfgtext = "display: {score_seconds: 0.0, width: 320, height: 180, fullscreen: true}\n"
    _, stick = lrsim_run(
        monkeypatch, tmp_path, ["--input", "mouse", "--duration", "0.3"], script, cfgtext
    )
    out = out_json(capsys)
    width = out["timing"]["window"][0]
    assert width != 320 and out["input"]["width"] == width
    # (SDL itself moves the pointer when the fullscreen window opens; from tick 11 on it is ours)
    np.testing.assert_allclose(stick[11:21], mouse_axis(256, width) * DEG17, atol=1e-12)
    np.testing.assert_allclose(stick[21:], DEG17, atol=1e-12)
    assert stick[11] < -0.4 * DEG17  # 256 px of 320 would be +0.6
