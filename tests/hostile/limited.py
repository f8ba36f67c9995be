"""One lrsim command as a real subprocess under limits: a wall-clock timeout and an
address-space cap (RLIMIT_AS), so that a hang or a blow-up fails the test that runs it
instead of the machine. These are limits, not timings (speed is shown by ``lrsim bench``)."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from tests import forkserver

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy",
       "SDL_AUDIODRIVER": "dummy", "PYGAME_HIDE_SUPPORT_PROMPT": "1"}
#: The address-space cap of every case: lrsim runs in ~0.5 GB; the issue's blow-ups took > 3 GB.
MEMORY_CAP = 3 * 1024**3


def _cap() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


@dataclass
class Result:
    code: int
    stdout: str
    stderr: str

    @property
    def err_lines(self) -> list[str]:
        return [x for x in self.stderr.splitlines() if x.strip()]

    def one_line_refusal(self) -> str:
        """Exit 2 with one line (two at most) on stderr and no traceback: the line."""
        assert "Traceback" not in self.stderr, self.stderr
        assert self.code == 2, (self.code, self.stderr[-2000:])
        assert 1 <= len(self.err_lines) <= 2, self.stderr
        return self.err_lines[0]


def lrsim(*args: str, timeout: float = 60.0, cwd: Path | None = None,
          stdin: str | None = None) -> Result:
    """``lrsim ARGS`` (as ``python -m app``, forked from a warm server: tests/forkserver.py)
    under the limits; a timeout fails the test."""
    try:
        r = forkserver.run(list(args), cwd=cwd or ROOT, env=ENV, timeout=timeout,
                           memory_cap=MEMORY_CAP, input=stdin)
    except subprocess.TimeoutExpired as exc:
        raise AssertionError(f"lrsim {' '.join(args)}: no answer within {timeout} s") from exc
    return Result(r.returncode, r.stdout, r.stderr)


def python(code: str, *args: str, timeout: float = 60.0) -> Result:
    """A short Python program (``sys.argv[1:]`` = args) under the same limits."""
    try:
        r = subprocess.run([PY, "-c", code, *args], cwd=ROOT, env=ENV, capture_output=True,
                           text=True, timeout=timeout, preexec_fn=_cap)
    except subprocess.TimeoutExpired as exc:
        raise AssertionError(f"no answer within {timeout} s") from exc
    return Result(r.returncode, r.stdout, r.stderr)
