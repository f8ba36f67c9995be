"""The display's latency record and its fixed visual delay: every drawn frame's time from
its tick's start to the flip's return is recorded (p50/p99/max), and with
``display.visual_delay_ms`` the scene draws the state of tick k - delay (the paper's ~40 ms
visual delay replicated on a faster display)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.display import DisplaySink


class StateLog:
    """A scene that remembers which run time it was asked to draw."""

    name = "log"

    def __init__(self) -> None:
        self.t: list[float] = []

    def draw(self, canvas, state) -> None:
        self.t.append(state.t)
        canvas.fill((0, 0, 0))


@pytest.mark.parametrize("delay_ms, ticks", [(0.0, 0), (40.0, 4), (45.0, 4), (10.0, 1)])
def test_the_scene_draws_the_state_of_tick_k_minus_the_delay(cfg, delay_ms, ticks,
                                                            monkeypatch):
    from app.runs import Rig, RunSpec, fly, open_window

    c = cfg.replace(**{"display.width": 320, "display.height": 180, "display.draw_every": 1,
                       "display.score_seconds": 0.0, "display.visual_delay_ms": delay_ms})
    scene = StateLog()
    sinks = []
    orig = DisplaySink.present

    def present(sink, item):  # the tick of every flip, as the display records it
        sinks.append(sink)
        return orig(sink, item)

    monkeypatch.setattr(DisplaySink, "present", present)
    with Rig(window=open_window(c)) as rig:
        out = fly(RunSpec(c, input="model", duration_s=0.3, realtime=True, window=True), rig,
                  scene=scene)
    assert out.complete and out.timing["visual_delay_ticks"] == ticks
    assert out.timing["frames_handed"] == 30
    shown, _ = sinks[0].presented()
    assert shown.size == out.timing["frames_presented"] >= 1
    # the display shows the newest tick it can, each flip a later one than the last; every
    # flip of tick k draws the state of tick k - delay (the first draw is the warm-up's)
    assert (np.diff(shown) > 0).all()
    drawn = scene.t[1:]
    want = [0.01 * max(0, k - ticks) for k in shown]
    assert drawn == pytest.approx(want, abs=1e-12)


def test_input_to_flip_is_recorded_for_every_drawn_frame(cfg):
    from app.runs import Rig, RunSpec, fly, open_window

    c = cfg.replace(**{"display.width": 320, "display.height": 180,
                       "display.score_seconds": 0.0})
    with Rig(window=open_window(c)) as rig:
        out = fly(RunSpec(c, input="model", duration_s=0.5, realtime=True, window=True), rig)
    t = out.timing
    p50, p99, mx = (t[f"input_to_flip_{q}_ms"] for q in ("p50", "p99", "max"))
    assert all(math.isfinite(v) for v in (p50, p99, mx))
    assert 0.0 < p50 <= p99 <= mx  # after the tick's start, in order
    assert t["vsync"] is False  # asked for none; the dummy driver has none anyway
