"""The package's conformance checkers (``plant.checks``, ``scenes.checks``,
``io_devices.checks``) run over every registered entry: every input source of
``sessions.sources.SOURCES`` (the joystick on SDL's virtual joystick, the replay on a
committed recording), every sink the run builder makes, every scene of ``scenes.SCENES`` and
every platform of ``io_devices.platforms.PLATFORMS``; and each checker fails on an object
that breaks its protocol."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from io_devices.checks import check_platform
from io_devices.platforms import PLATFORMS
from plant.checks import ConformanceError, check_sink, check_source
from scenes import SCENES
from scenes.checks import check_scene
from sessions.sources import SOURCES

FIXTURE = Path(__file__).parent.parent / "fixtures" / "v1_732bcd9_rlff_seed3.lrrun"


def _make_source(name, cfg, stack):
    from io_devices.sdl import init_pygame

    init_pygame()
    opts = {}
    if name == "joystick":
        from io_devices.sdl_virtual import VirtualJoystick

        vj = stack.enter_context(VirtualJoystick())
        vj.set_axis(0, 1.0)
        opts["joystick"] = vj.device_index
    if name == "replay":
        from sessions.runfile import read_run

        opts["replay"] = read_run(FIXTURE)
    return SOURCES.get(name).make(cfg, **opts)


@pytest.mark.parametrize("name", SOURCES.names())
def test_every_registered_source_conforms(cfg, name):
    import contextlib

    with contextlib.ExitStack() as stack:
        check_source(_make_source(name, cfg, stack), cfg)


def test_registered_sources_are_the_inputs():
    from sessions.sources import live_inputs

    assert live_inputs() == ("joystick", "keyboard", "mouse", "model")
    assert "replay" in SOURCES and "replay" not in live_inputs()


def _sinks(cfg, tmp_path):
    """Every sink ``app.runs.fly`` puts into a run, made as it makes them."""
    from app.display import DisplaySink, EveryNth
    from app.loop import ScoreKeeper
    from app.runs import open_window
    from io_devices.motion import MotionPublisher
    from scenes import make_scene
    from sessions.recorder import Recorder
    from sessions.replay import FrameCapture

    c = cfg.replace(**{"display.width": 320, "display.height": 180,
                       "display.score_seconds": 0.0, "motion.connect_wait_s": 0.0})
    port = _free_port()
    yield "score keeper", ScoreKeeper()
    yield "recorder", Recorder(tmp_path / "r.lrrun")
    yield "motion", MotionPublisher(f"tcp://127.0.0.1:{port}", c)
    yield "frame capture", FrameCapture(200)
    w = open_window(c)
    try:
        yield "display", DisplaySink(w, make_scene("outside", c, w.width, w.height), c)
        yield "display every 3rd", EveryNth(
            DisplaySink(w, make_scene("schematic", c, w.width, w.height), c), 3)
    finally:
        w.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_every_sink_of_the_builder_conforms(cfg, tmp_path):
    seen = []
    for name, sink in _sinks(cfg, tmp_path):
        check_sink(sink, cfg)
        seen.append(name)
    assert len(seen) == 6
    from sessions.runfile import read_run

    assert read_run(tmp_path / "r.lrrun").n_ticks == 120  # the recorder wrote what it saw


@pytest.mark.parametrize("name", SCENES.names())
def test_every_registered_scene_conforms(cfg, name):
    check_scene(SCENES.get(name)(cfg, 640, 360))


@pytest.mark.parametrize("name", PLATFORMS.names())
def test_every_registered_platform_conforms(cfg, name):
    check_platform(PLATFORMS.get(name)(cfg.bridge, 1.0 / cfg.bridge.rate_hz))


# ------------------------------------------------------------------ the checkers can fail


class GoodSource:
    kind = "good"
    channels: tuple[str, ...] = ()

    def reset(self, seed):
        self.v = 0.01 * seed

    def read(self, frame):
        return self.v

    def describe(self):
        return {"input": self.kind}

    def close(self):
        pass


class PastTheStop(GoodSource):
    def read(self, frame):
        return 1.0  # rad: past +-17 deg


class Forgetful(GoodSource):
    def reset(self, seed):
        self.v = getattr(self, "v", 0.0) + 0.01  # ignores the seed


class Unnamed(GoodSource):
    def describe(self):
        return {"input": "other"}


class IntReader(GoodSource):
    def read(self, frame):
        return 0


def test_check_source_passes_a_good_source_and_fails_each_fault(cfg):
    check_source(GoodSource(), cfg)
    for bad, words in [(PastTheStop(), "past the stick's travel"),
                       (Forgetful(), "same seed"), (Unnamed(), "is not the kind"),
                       (IntReader(), "not a finite float")]:
        with pytest.raises(ConformanceError, match=words):
            check_source(bad, cfg)


def test_check_sink_and_scene_and_platform_fail_on_faults(cfg):
    from plant.protocols import SinkBase

    class BadStats(SinkBase):
        def stats(self):
            return ["not", "a", "dict"]

    class NoClose:
        def start(self, run): ...
        def on_event(self, k, name, data): ...
        def on_frame(self, k, frame): ...
        def on_block(self, k0, rows): ...
        def stats(self): return {}

    check_sink(SinkBase(), cfg)
    with pytest.raises(ConformanceError, match="stats"):
        check_sink(BadStats(), cfg)
    with pytest.raises(ConformanceError, match="close: missing"):
        check_sink(NoClose(), cfg)

    class Blank:
        name = "blank"

        def draw(self, canvas, state):
            pass

    class Restless:
        name = "restless"
        n = 0

        def draw(self, canvas, state):
            self.n += 1
            canvas.fill((self.n % 256, 0, 0))

    with pytest.raises(ConformanceError, match="nothing drawn"):
        check_scene(Blank())
    with pytest.raises(ConformanceError, match="two ways"):
        check_scene(Restless())

    class NanPlatform:
        name = "nan"

        def command(self, tick, stamp_ns, out): ...
        def feedback(self): return {"roll": float("nan")}
        def stats(self): return {}
        def close(self): ...

    with pytest.raises(ConformanceError, match="not finite"):
        check_platform(NanPlatform())
