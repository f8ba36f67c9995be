"""``python -m app ARGS`` as its own process, forked from a warm server instead of started.

Most command-line tests (tests/hostile above all) run ``lrsim`` hundreds of times, and each
fresh interpreter spends ~0.6 s importing numpy and numba and loading the compiled kernels
before it reads its first argument: that start-up was most of the suite's time. The server
here is a separate, single-threaded process that has done those imports once; for each
command it forks a child, which is a real process with its own pid, file descriptors 0-2,
working folder, environment, exit status and signals, and runs ``app/__main__.py`` as
``python -m app`` would. Only the interpreter's start-up and imports are shared.

Not for tests about start-up itself (what a command imports, how long it takes to start),
about signals sent to a whole process group, or about a cold compile cache: those start
``sys.executable`` themselves.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_lock = threading.Lock()
_server: subprocess.Popen | None = None


def _start() -> subprocess.Popen:
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
           "PYGAME_HIDE_SUPPORT_PROMPT": "1", "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "tests.forkserver_main"], cwd=ROOT, env=env,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)
    line = p.stdout.readline()
    if json.loads(line or b"{}").get("ready") is not True:
        p.kill()
        raise RuntimeError(f"the fork server did not start: {line!r}")
    return p


def _get() -> subprocess.Popen:
    global _server
    if _server is None or _server.poll() is not None:
        _server = _start()
    return _server


def _read_line(p: subprocess.Popen, timeout: float | None) -> dict | None:
    fd = p.stdout.fileno()
    ready, _, _ = select.select([fd], [], [], timeout)
    if not ready:
        return None
    line = p.stdout.readline()
    if not line:
        raise RuntimeError("the fork server died")
    return json.loads(line)


def _text(b: bytes) -> str:
    """As ``subprocess.run(text=True)`` reads it: universal newlines."""
    return b.decode(errors="replace").replace("\r\n", "\n").replace("\r", "\n")


def run(args: list[str], *, env: dict[str, str] | None = None, cwd: str | Path | None = None,
        input: str | bytes | None = None, timeout: float | None = 300.0,
        memory_cap: int | None = None, text: bool = True) -> subprocess.CompletedProcess:
    """``python -m app *args`` in a forked child: a CompletedProcess as ``subprocess.run``
    with ``capture_output=True`` gives it (``returncode`` is ``-N`` for a signal N).
    On ``timeout`` the child is killed and ``subprocess.TimeoutExpired`` raised."""
    argv = [str(a) for a in args]
    with _lock, tempfile.TemporaryDirectory(prefix="lrsim-fork-") as tmp:
        out, err, inp = (os.path.join(tmp, n) for n in ("out", "err", "in"))
        if input is not None:
            Path(inp).write_bytes(input.encode() if isinstance(input, str) else input)
        req = {"argv": argv, "env": dict(env if env is not None else os.environ),
               "cwd": str(cwd or os.getcwd()), "out": out, "err": err,
               "stdin": inp if input is not None else None, "memory_cap": memory_cap}
        p = _get()
        p.stdin.write(json.dumps(req).encode() + b"\n")
        pid = _read_line(p, 60.0)
        if pid is None:
            raise RuntimeError("the fork server did not answer")
        done = _read_line(p, timeout)
        if done is None:
            os.kill(pid["pid"], signal.SIGKILL)
            _read_line(p, 60.0)
            raise subprocess.TimeoutExpired(["python", "-m", "app", *argv], timeout or 0.0)
        rb, eb = Path(out).read_bytes(), Path(err).read_bytes()
        so = _text(rb) if text else rb
        se = _text(eb) if text else eb
        return subprocess.CompletedProcess([sys.executable, "-m", "app", *argv], done["rc"],
                                           so, se)
