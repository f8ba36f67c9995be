"""The fork server of tests/forkserver.py: import once, then fork one child per command.

Protocol (JSON lines): it prints ``{"ready": true}`` once warm; for each request on stdin
(``argv``, ``env``, ``cwd``, ``stdin``, ``out``, ``err``, ``memory_cap``) it prints
``{"pid": N}`` when the child is forked and ``{"pid": N, "rc": R}`` when it has ended
(``R`` as subprocess gives it: ``-N`` for a signal). It stays single-threaded, so a fork
never copies a lock another thread holds.
"""

from __future__ import annotations

import atexit
import io
import json
import os
import resource
import runpy
import signal
import sys
import threading
import traceback
import warnings

MAIN = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "app",
                    "__main__.py")


def _preload() -> list[warnings.WarningMessage]:
    """What every ``lrsim`` process imports and loads before it acts; the warnings a fresh
    process would print while doing so (each child prints them again)."""
    with warnings.catch_warnings(record=True) as seen:
        import app.cli
        import app.commands.common  # noqa: F401
        import app.runs  # noqa: F401
        import sessions.runfile  # noqa: F401

        app.cli.build_parser()
        from app.clock import SimClock
        from app.config import load_config
        from app.loop import run
        from pilot_models.batch import simulate
        from pilot_models.model_pilot import ModelPilot

        cfg = load_config()
        simulate(cfg, "RLFF", remnant=True, duration_s=1.0)
        run(cfg, SimClock(), ModelPilot(cfg), [], duration_s=1.0)
    return list(seen)


def _child(req: dict, seen: list[warnings.WarningMessage]) -> int:
    """Become ``python -m app ARGV`` with the request's folder, environment and files."""
    if req.get("memory_cap"):
        cap = int(req["memory_cap"])
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    os.chdir(req["cwd"])
    os.environ.clear()
    os.environ.update(req["env"])
    fin = os.open(req["stdin"] or os.devnull, os.O_RDONLY)
    fout = os.open(req["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    ferr = os.open(req["err"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    for fd, target in ((fin, 0), (fout, 1), (ferr, 2)):
        os.dup2(fd, target)
        os.close(fd)
    enc = "utf-8"
    sys.stdin = sys.__stdin__ = io.TextIOWrapper(io.BufferedReader(io.FileIO(0, "r",
                                                 closefd=False)), encoding=enc)
    sys.stdout = sys.__stdout__ = io.TextIOWrapper(io.BufferedWriter(io.FileIO(1, "w",
                                                   closefd=False)), encoding=enc)
    sys.stderr = sys.__stderr__ = io.TextIOWrapper(
        io.BufferedWriter(io.FileIO(2, "w", closefd=False)), encoding=enc,
        errors="backslashreplace", line_buffering=True)
    for w in seen:
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    sys.argv = [MAIN, *req["argv"]]
    code = 0
    try:
        runpy.run_module("app", run_name="__main__", alter_sys=True)
    except SystemExit as exc:
        if exc.code is None:
            code = 0
        elif isinstance(exc.code, int):
            code = exc.code
        else:
            print(exc.code, file=sys.stderr)
            code = 1
    except KeyboardInterrupt:
        traceback.print_exc()
        code = -signal.SIGINT  # CPython ends by the signal itself: status -2
    except BaseException:  # noqa: BLE001 - as the interpreter does: a traceback, status 1
        traceback.print_exc()
        code = 1
    shutdown = getattr(threading, "_shutdown", None)
    if shutdown is not None:
        shutdown()
    atexit._run_exitfuncs()
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except Exception:  # noqa: BLE001 - a flush that fails is status 120, as in CPython
            code = 120
    if code == -signal.SIGINT:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    return code


def main() -> None:
    seen = _preload()
    proto_in = sys.stdin.buffer
    proto_out = os.fdopen(os.dup(1), "wb", buffering=0)
    proto_out.write(b'{"ready": true}\n')
    while True:
        line = proto_in.readline()
        if not line:
            return
        req = json.loads(line)
        pid = os.fork()
        if pid == 0:
            proto_out.close()  # the child's copy: the server's pipe is the server's alone
            try:
                code = _child(req, seen)
            except BaseException:  # noqa: BLE001 - never back into the server's loop
                traceback.print_exc()
                code = 1
            os._exit(code & 0xFF)
        proto_out.write(json.dumps({"pid": pid}).encode() + b"\n")
        _, status = os.waitpid(pid, 0)
        proto_out.write(json.dumps({"pid": pid, "rc": os.waitstatus_to_exitcode(status)})
                        .encode() + b"\n")


if __name__ == "__main__":
    main()
