"""Run files recorded before remnant.intensity existed keep verifying bit for bit: their
header config is upgraded to the unit variance per tick it meant (SPEC §7)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.cli import main as cli
from app.clock import SimClock
from app.config import from_dict
from app.loop import run
from app.runs import verify
from pilot_models.model_pilot import ModelPilot
from plant import channels as ch
from sessions.replay import FrameCapture
from sessions.runfile import read_run, upgrade_config

#: Recorded by main at 732bcd9 (before the intensity existed) with
#: lrsim headless --pilot RLFF --seed 3 --duration 7 --record FILE (docs/FORMAT.md)
OLD = Path(__file__).resolve().parents[1] / "fixtures" / "v1_732bcd9_rlff_seed3.lrrun"


def test_old_header_has_no_intensity_and_means_unit_variance():
    d = read_run(OLD)
    assert d.complete and d.n_ticks == 700 and d.run["remnant"] is True
    assert "intensity" not in d.header["config"]["remnant"]
    assert d.header["software"]["git_commit"].startswith("732bcd9")
    cfg = d.config
    assert cfg.remnant.intensity == 1.0 / d.rate_hz == 0.01
    assert cfg.remnant.intensity / cfg.timing.dt == 1.0


def test_old_run_file_verifies(capsys):
    res = verify(OLD)
    assert res.ok and res.modes == ["stick", "model"] and res.first is None
    assert cli(["replay", str(OLD), "--verify"]) == 0
    assert "700 ticks bit-identical" in capsys.readouterr().out


def test_without_the_upgrade_the_old_remnant_is_not_reproduced():
    """Read as a current config (the calibrated intensity), the same seed gives another
    remnant: the upgrade is what keeps the old file verifying."""
    d = read_run(OLD)
    plain = from_dict(d.header["config"])
    assert plain.remnant.intensity != d.config.remnant.intensity
    for cfg, same in ((plain, False), (d.config, True)):
        cap = FrameCapture(d.n_ticks)
        run(cfg, SimClock(cfg.timing.rate_hz), ModelPilot(cfg, model="RLFF", remnant=True),
            [cap], seed=3, duration_s=7.0)
        rem = cap.frames[:, ch.REMNANT]
        assert np.array_equal(rem, d.channels["remnant"]) is same


def test_new_runs_carry_the_intensity(tmp_path, cfg):
    from sessions.recorder import Recorder

    c = cfg.replace(**{"remnant.intensity": 0.0123, "timing.rate_hz": 200.0})
    path = tmp_path / "new.lrrun"
    run(c, SimClock(200.0), ModelPilot(c), [Recorder(path)], seed=2, duration_s=6.0)
    d = read_run(path)
    assert d.header["config"]["remnant"]["intensity"] == 0.0123
    assert d.config.remnant.intensity == 0.0123  # kept, not replaced by 1 / rate_hz
    assert verify(path).ok


def test_upgrade_fills_the_value_at_the_files_rate(cfg):
    from app.config import to_dict

    tree = to_dict(cfg.replace(**{"timing.rate_hz": 200.0}))
    del tree["remnant"]["intensity"]
    up = upgrade_config(tree, from_dict(tree))
    assert up.remnant.intensity == 1.0 / 200.0 and up.remnant.intensity / up.timing.dt == 1.0
    tree = to_dict(cfg)
    assert upgrade_config(tree, from_dict(tree)) == cfg
