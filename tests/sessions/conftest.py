"""Fixtures for the sessions tests: real recordings made by the real loop."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.clock import SimClock
from app.config import Config
from app.loop import run
from pilot_models.model_pilot import ModelPilot
from sessions.recorder import Recorder


def record_model_run(
    cfg: Config, path: Path, *, seed: int = 3, duration_s: float = 8.0, meta: dict | None = None,
    block_s: float = 0.5, model: str | None = None,
):
    """Fly a model-pilot run through the loop with a Recorder; return the outcome."""
    cfg = cfg.replace(**{"timing.block_s": block_s})
    return run(
        cfg, SimClock(cfg.timing.rate_hz), ModelPilot(cfg, model=model),
        [Recorder(path, meta)], seed=seed, duration_s=duration_s,
    )


@pytest.fixture(scope="module")
def model_run(tmp_path_factory, cfg) -> Path:
    """An 8 s RLFF run with remnant, recorded."""
    path = tmp_path_factory.mktemp("rec") / "model.lrrun"
    record_model_run(cfg, path)
    return path
