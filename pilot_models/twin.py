"""A forked twin of this process for the independent jobs of one computation, so that one
fit uses both cores of the machine.

Why a fork and not a pool: the twin starts as a copy of the fitting process, with its
modules imported, its compiled kernels loaded and its problems built (~1 s of start-up
a spawned worker would pay again), and it needs nothing sent but each job's few numbers.
The jobs are pure functions of their arguments and of that shared state, so a batch mapped
over both processes gives what the serial loop gives, bit for bit, in the same order.

The twin exits when its pipe closes (the parent closed it, finished, or died: kill -9
included) and on any signal or error, without running the parent's exit handlers
(``os._exit``). A job that fails in the twin is run again in the parent, so an error is
raised where it would have been raised serially.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Any


def available() -> bool:
    """A twin can help here: Linux (fork is safe for what the fit holds: no threads of
    its own, OpenBLAS shuts its pool down across a fork) and at least two usable cores."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        return len(os.sched_getaffinity(0)) >= 2
    except OSError:
        return (os.cpu_count() or 1) >= 2


class Twin:
    """``map(fn, jobs)``: ``fn(state, *job)`` for every job, every other one in the twin.
    Use as a context manager; ``state`` is what the jobs share (read in the twin as it was
    at the fork)."""

    def __init__(self, state: Any) -> None:
        import multiprocessing.connection as mpc
        import socket

        self.state = state
        here, there = socket.socketpair()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the twin
            here.close()
            code = 0
            try:
                _serve(mpc.Connection(there.detach()), state)
            except BaseException:  # noqa: BLE001 - a signal or a broken pipe: just go
                code = 1
            finally:
                os._exit(code)
        there.close()
        self.pid = pid
        self.conn = mpc.Connection(here.detach())

    def map(self, fn: Callable, jobs: Sequence[tuple]) -> list:
        jobs = list(jobs)
        if len(jobs) < 2 or self.conn is None:
            return [fn(self.state, *j) for j in jobs]
        theirs = jobs[1::2]
        try:
            self.conn.send((fn, theirs))
        except OSError:
            self.close()
            return [fn(self.state, *j) for j in jobs]
        mine = [fn(self.state, *j) for j in jobs[0::2]]
        try:
            got = self.conn.recv()
        except (OSError, EOFError):  # the twin is gone: its share here
            self.close()
            got = None
        out: list = []
        for k, m in enumerate(mine):
            out.append(m)
            if k < len(theirs):
                if got is not None and got[k][0]:
                    out.append(got[k][1])
                else:  # failed there (or the twin died): here, raising as serially
                    out.append(fn(self.state, *theirs[k]))
        return out

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
            self.conn = None
            try:
                os.waitpid(self.pid, 0)
            except ChildProcessError:
                pass

    def __enter__(self) -> Twin:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _serve(conn, state: Any) -> None:
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        fn, jobs = msg
        res = []
        for j in jobs:
            try:
                res.append((True, fn(state, *j)))
            except Exception:  # noqa: BLE001 - run again in the parent, which raises it
                res.append((False, None))
        conn.send(res)
