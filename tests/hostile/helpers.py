"""The command line run as a real process, and what a refusal must look like."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def lrsim(*args: str, timeout: float = 300.0, cwd: Path | None = None,
          preexec_fn=None) -> subprocess.CompletedProcess:
    """``python -m app ARGS`` as the user runs it."""
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
           "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "app", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env=env, preexec_fn=preexec_fn)


def one_line_error(res: subprocess.CompletedProcess, cmd: str) -> str:
    """The one stderr line of an exit-2 refusal (asserted), without its prefix."""
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, (res.returncode, res.stdout[-500:], res.stderr[-1500:])
    assert len(lines) == 1 and lines[0].startswith(f"lrsim {cmd}: "), lines
    assert "Traceback" not in res.stderr
    return lines[0][len(f"lrsim {cmd}: "):]
