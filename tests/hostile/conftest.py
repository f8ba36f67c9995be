"""Fixtures of the hostile-input tests (issue 13): short real recordings, and real full and
read-only file systems (a tmpfs mounted for the test, root only)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.hostile.corpus import record
from tests.hostile.helpers import lrsim, mounted_tmpfs


@pytest.fixture(scope="session")
def recorded(tmp_path_factory) -> Path:
    """A real 12 s run file (headless RLFF), recorded once; copy it before touching it."""
    d = tmp_path_factory.mktemp("recorded")
    p = lrsim("headless", "--duration", "12", "--record", "r.lrrun", cwd=d)
    assert p.returncode == 0, p.stderr
    return d / "r.lrrun"


@pytest.fixture
def small_disk():
    """A 200 KiB file system: a 3 s run fits, a 60 s one does not."""
    with mounted_tmpfs("size=200k") as d:
        yield d


@pytest.fixture
def read_only_dir():
    """A read-only file system (root ignores permission bits; it cannot ignore this)."""
    with mounted_tmpfs("size=64k,ro") as d:
        yield d


@pytest.fixture(scope="session")
def run12(tmp_path_factory) -> Path:
    """A 12 s RLFF run with remnant (seed 3), 0.5 s blocks: window 500..1199, a reposition."""
    return record(tmp_path_factory.mktemp("hostile") / "run12.lrrun", seed=3)


@pytest.fixture(scope="session")
def other12(tmp_path_factory) -> Path:
    return record(tmp_path_factory.mktemp("hostile") / "other12.lrrun", seed=4)
