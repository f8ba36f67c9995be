"""The fork server (tests/forkserver.py) stands in for a fresh ``python -m app`` in most
command-line tests: what a forked child prints, and its exit status, must be a fresh
process's, byte for byte, or those tests would test something else."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests import forkserver

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
       "PYTHONPATH": str(ROOT)}

CASES = [
    ["--version"],
    ["headless", "--seed", "-1"],
    ["headless", "--pilot", "NOPE"],
    ["headless", "--duration", "2", "--no-remnant", "--json"],
    ["config", "--config", "missing.yaml"],
    ["summary", "."],
]


@pytest.mark.parametrize("argv", CASES, ids=" ".join)
def test_a_forked_command_is_a_fresh_process(tmp_path, argv):
    fresh = subprocess.run([sys.executable, "-m", "app", *argv], capture_output=True, text=True,
                           cwd=tmp_path, env=ENV, timeout=120)
    forked = forkserver.run(argv, cwd=tmp_path, env=ENV, timeout=120)
    assert (forked.returncode, forked.stdout, forked.stderr) == (
        fresh.returncode, fresh.stdout, fresh.stderr)


def test_the_child_gets_its_folder_environment_and_stdin(tmp_path):
    (tmp_path / "u.yaml").write_text("stick: {gain: 2.5}\n")
    r = forkserver.run(["config", "--config", "u.yaml"], cwd=tmp_path,
                       env={**ENV, "LRSIM_TEST_MARK": "1"}, input="", timeout=60)
    assert r.returncode == 0 and "gain: 2.5" in r.stdout, r.stderr


def test_a_child_that_hangs_is_killed_at_the_timeout(tmp_path):
    t0 = time.monotonic()
    with pytest.raises(subprocess.TimeoutExpired):
        forkserver.run(["headless", "--realtime", "--duration", "30"], cwd=tmp_path, env=ENV,
                       timeout=1.0)
    assert time.monotonic() - t0 < 10.0
    # the server goes on serving
    assert forkserver.run(["--version"], env=ENV, timeout=60).returncode == 0
