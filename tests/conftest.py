"""Shared test setup: headless SDL everywhere, the packaged default configuration."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from app.config import Config, load_config  # noqa: E402


@pytest.fixture(scope="session")
def cfg() -> Config:
    return load_config()


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels(cfg: Config) -> None:
    """Compile (or load) the numba kernels once before any test, so that subprocesses under
    test (a simulator streaming to a bridge, say) never stall for seconds compiling them on a
    machine whose cache is cold."""
    from app.clock import SimClock
    from app.loop import run
    from pilot_models.batch import simulate
    from pilot_models.model_pilot import ModelPilot
    from plant.task import disturbance, target
    from scenes.raster import draw_segments, fill_strips

    simulate(cfg, "RLFF", remnant=True, duration_s=1.0)
    run(cfg, SimClock(), ModelPilot(cfg), [], duration_s=1.0)
    target(0.0, cfg)
    disturbance(0.0, cfg)
    px = np.zeros((4, 4), dtype=np.uint32)  # the scenes' compiled fills
    fill_strips(px, 4, (1.0, 1.0), (0.0, -1.0), np.zeros(1), np.arange(2, dtype=np.uint32))
    draw_segments(px, 4, np.zeros((1, 2)), np.ones((1, 2)), 1)
