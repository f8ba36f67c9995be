"""replay --verify: bit-identical re-simulation of every run kind, and a file whose samples
were altered fails at the altered tick."""

from __future__ import annotations

import math

import numpy as np

from app.cli import main as cli
from app.clock import SimClock
from app.loop import run
from app.runs import verify
from sessions.recorder import Recorder
from sessions.replay import ReplaySource
from sessions.runfile import read_run


class Scripted:
    """A non-model source (like a joystick): a fixed stick signal, beyond the clamp at times."""

    kind = "scripted"
    channels: tuple[str, ...] = ()

    def reset(self, seed):
        self.k = 0

    def read(self, frame):
        self.k += 1
        return 0.4 * math.sin(0.05 * self.k) + 0.1 * math.sin(0.9 * self.k)

    def close(self):
        pass

    def describe(self):
        return {"input": "joystick", "device": "scripted test signal"}


def test_model_run_with_remnant_verifies(model_run, capsys):
    d = read_run(model_run)
    assert d.run["remnant"] is True and np.any(d.channels["remnant"] != 0.0)
    res = verify(model_run)
    assert res.ok and res.modes == ["stick", "model"] and res.ticks == 800 and res.first is None
    assert cli(["replay", str(model_run), "--verify"]) == 0
    assert "bit-identical" in capsys.readouterr().out


def test_replayed_and_scripted_runs_verify(model_run, tmp_path, cfg):
    # a run whose stick came from a replay of a model run (not a model pilot)
    again = tmp_path / "again.lrrun"
    src = ReplaySource(model_run)
    run(cfg, SimClock(), src, [Recorder(again)], seed=3, duration_s=8.0)
    a, b = read_run(again), read_run(model_run)
    assert a.run["input"] == "replay"
    for name in ("stick", "u", "phi", "y", "e_y", "remnant"):
        assert np.array_equal(a.channels[name], b.channels[name])
    res = verify(again)
    assert res.ok and res.modes == ["stick"]
    # a scripted (joystick-like) source
    js = tmp_path / "js.lrrun"
    run(cfg, SimClock(), Scripted(), [Recorder(js)], duration_s=6.0)
    assert read_run(js).channels["stick"].max() == cfg.stick.max_deflection_rad  # clamped
    assert verify(js).ok


def _flip(path, out, name, k, byte=2):
    d = read_run(path)
    raw = bytearray(path.read_bytes())
    i = raw.find(d.channels[name][k].tobytes())
    assert i > 0
    raw[i + byte] ^= 0x01
    out.write_bytes(bytes(raw))
    return out


def test_altered_samples_fail(model_run, tmp_path, capsys):
    bad = _flip(model_run, tmp_path / "bad_phi.lrrun", "phi", 437)
    res = verify(bad)
    assert not res.ok and res.first.tick == 437 and res.first.channel == "phi"
    assert cli(["replay", str(bad), "--verify"]) == 1
    out = capsys.readouterr()
    assert "DIFFERS at tick 437, channel phi" in out.out and "checksum" in out.err
    # an altered stick changes u at that tick in the stick re-simulation
    bad = _flip(model_run, tmp_path / "bad_stick.lrrun", "stick", 612, byte=3)
    res = verify(bad)
    assert not res.ok and res.first.tick == 612 and res.first.channel in ("u", "stick")


def test_torn_model_run_verifies_what_it_holds(model_run, tmp_path):
    raw = model_run.read_bytes()
    torn = tmp_path / "torn.lrrun"
    torn.write_bytes(raw[: len(raw) // 2])
    d = read_run(torn)
    assert not d.complete and 0 < d.n_ticks < 800
    res = verify(torn)
    assert res.ok and res.ticks == d.n_ticks
