"""Fixtures of the hostile-input tests: short real recordings."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.hostile.corpus import record


@pytest.fixture(scope="session")
def run12(tmp_path_factory) -> Path:
    """A 12 s RLFF run with remnant (seed 3), 0.5 s blocks: window 500..1199, a reposition."""
    return record(tmp_path_factory.mktemp("hostile") / "run12.lrrun", seed=3)


@pytest.fixture(scope="session")
def other12(tmp_path_factory) -> Path:
    return record(tmp_path_factory.mktemp("hostile") / "other12.lrrun", seed=4)
