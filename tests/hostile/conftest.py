"""Hostile input (issue 13): the real CLI in a subprocess, real files, real signals, real
full and read-only file systems (a tmpfs mounted for the test, root only)."""

from __future__ import annotations

import contextlib
import hashlib
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from tests.hostile.corpus import record

ROOT = Path(__file__).resolve().parents[2]


def lrsim(*args: str, cwd: Path, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    """``lrsim ARGS`` as a user types it: its own process, stdout and stderr captured."""
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
           "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "app", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout, **kw)


def refused(p: subprocess.CompletedProcess, *words: str, last_line: bool = False) -> str:
    """Exit 2, no traceback, one line on stderr naming ``words``; the line. With
    ``last_line`` (argparse's errors, whose usage lines are another finding's) the error is
    the last line."""
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr, p.stderr
    lines = [ln for ln in p.stderr.strip().splitlines()
             if not ln.startswith("error: XDG_RUNTIME_DIR")]  # SDL's dummy driver says so
    if not last_line:
        assert len(lines) == 1, p.stderr
    for w in words:
        assert w in lines[-1], (w, lines[-1])
    return lines[-1]


def digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def recorded(tmp_path_factory) -> Path:
    """A real 12 s run file (headless RLFF), recorded once; copy it before touching it."""
    d = tmp_path_factory.mktemp("recorded")
    p = lrsim("headless", "--duration", "12", "--record", "r.lrrun", cwd=d)
    assert p.returncode == 0, p.stderr
    return d / "r.lrrun"


@contextlib.contextmanager
def mounted_tmpfs(options: str):
    """A tmpfs of ours, mounted for the block (root only; skipped elsewhere)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    d = Path(tempfile.mkdtemp(prefix="lrsim-hostile-"))
    m = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d)],
                       capture_output=True, text=True)
    if m.returncode != 0:
        d.rmdir()
        pytest.skip(f"cannot mount a tmpfs: {m.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)
        with contextlib.suppress(OSError):
            d.rmdir()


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
