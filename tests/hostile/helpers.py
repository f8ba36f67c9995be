"""The command line run as a real process, and what a refusal must look like."""

from __future__ import annotations

import contextlib
import hashlib
import os
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest

from tests import forkserver

ROOT = Path(__file__).resolve().parents[2]


def lrsim(*args: str, timeout: float = 300.0, cwd: Path | None = None,
          input: str | None = None, memory_cap: int | None = None
          ) -> subprocess.CompletedProcess:
    """``python -m app ARGS`` as the user runs it: its own process (forked from a warm
    server, tests/forkserver.py), output captured; ``memory_cap``: its address-space limit
    (RLIMIT_AS, bytes)."""
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
           "PYTHONPATH": str(ROOT)}
    return forkserver.run(list(args), env=env, cwd=cwd, input=input, timeout=timeout,
                          memory_cap=memory_cap)


def one_line_error(res: subprocess.CompletedProcess, cmd: str) -> str:
    """The one stderr line of an exit-2 refusal (asserted), without its prefix."""
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, (res.returncode, res.stdout[-500:], res.stderr[-1500:])
    assert len(lines) == 1 and lines[0].startswith(f"lrsim {cmd}: "), lines
    assert "Traceback" not in res.stderr
    return lines[0][len(f"lrsim {cmd}: "):]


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
