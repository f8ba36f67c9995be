"""The start pose's stream between runs, as a process of its own (docs/MOTION.md, "Before a
run"): ``python -m io_devices.ready_stream``, started by ``io_devices.motion.ReadyStream``.

Why a process: between runs the simulator's interpreter is busy with other things (a numba
kernel loading, a learning curve written, a window's fonts), and a thread of it falls silent
whenever the main thread holds the interpreter lock; a silence of the bridge's stale gap
(100 ms) fades the platform with the person on it. This process holds no lock anyone else
takes: it imports only the standard library, zmq and msgpack (it starts in about 0.1 s), asks
for SCHED_FIFO before its ZMQ I/O thread exists (so that thread inherits it), and sends the
pose it was told at a fixed rate, without catching up bursts after a stall.

Its own XPUB socket connects to the bridge's endpoint (CURVE keys when given); it sends
nothing until the bridge has subscribed, so no ``seq`` is spent on a message nobody hears.

The parent talks to it over stdin, one JSON object a line; it answers on stdout likewise:

- first line: ``{"endpoint", "hwm", "priority", "period_s", "curve": null | {"public",
  "secret", "server"} (z85)}`` -> ``{"up": true, "priority": "SCHED_FIFO 10" | "normal
  (...)"}`` once the socket is connected (or ``{"up": false, "error": ...}`` and exit 2);
- ``{"cmd": "pose", "pose": {...}, "seq": S, "not_before_ns": N}``: stream that pose as
  ``ready`` with seq S, S+1, ..., the first message not before N (CLOCK_MONOTONIC);
- ``{"cmd": "stop"}``: no message after this line is read; answers ``{"stopped": next_seq,
  "last_ns": stamp of the last message sent (0: none), "sent": n, "dropped": n}``;
- ``{"cmd": "quit"}`` or the end of stdin (the parent closed it or died, kill -9 included):
  exit at once, sending nothing more; the bridge then fades on the stale stream, as it must
  when the simulator is gone.
"""

from __future__ import annotations

import json
import os
import select
import sys
import time


def ask_fifo(priority: int) -> str:
    """SCHED_FIFO ``priority`` for this thread (and the threads it starts later: ZMQ's I/O
    thread); what it got, in words ("SCHED_FIFO N", or "normal (...)" with the reason)."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return "normal (not asked)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO {priority}"
    except (OSError, AttributeError) as exc:
        return f"normal (SCHED_FIFO {priority} refused: {exc.strerror or exc})"


class _Lines:
    """Lines from a raw fd without Python's buffering (select sees what is really there)."""

    def __init__(self, fd: int) -> None:
        self.fd, self.buf, self.eof = fd, b"", False

    def read(self) -> list[dict]:
        data = os.read(self.fd, 65536)
        if not data:
            self.eof = True
        self.buf += data
        *lines, self.buf = self.buf.split(b"\n")
        out = []
        for ln in lines:
            try:
                obj = json.loads(ln)
            except ValueError:
                continue
            if isinstance(obj, dict):
                out.append(obj)
        return out


def _say(obj: dict) -> None:
    os.write(1, (json.dumps(obj) + "\n").encode())


def main() -> int:
    import gc
    import signal

    # Ctrl-C in the terminal is the parent's to handle (it stops this stream when it is
    # ready to); the end of stdin is what ends this process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    gc.disable()  # a few small objects a message: nothing to collect, no pause at a bad time
    inp = _Lines(0)
    first: list[dict] = []
    while not first:
        if not select.select([0], [], [], None)[0]:
            continue
        first = inp.read()
        if inp.eof and not first:
            return 0
    conf, pending = first[0], first[1:]
    got = ask_fifo(int(conf.get("priority") or 0))
    import msgpack  # after the priority: the ZMQ context's I/O thread must inherit it
    import zmq

    ctx = zmq.Context()
    sock = ctx.socket(zmq.XPUB)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.SNDHWM, int(conf.get("hwm") or 4))
    curve = conf.get("curve")
    try:
        if curve:
            sock.curve_publickey = curve["public"].encode()
            sock.curve_secretkey = curve["secret"].encode()
            sock.curve_serverkey = curve["server"].encode()
        sock.connect(conf["endpoint"])
    except (zmq.ZMQError, KeyError, TypeError, ValueError) as exc:
        _say({"up": False, "error": f"{type(exc).__name__}: {exc}"})
        return 2
    _say({"up": True, "priority": got})
    period_ns = int(float(conf.get("period_s") or 0.01) * 1e9)
    pack = msgpack.Packer(use_bin_type=True).pack
    pose: dict | None = None
    seq = sent = dropped = last_ns = 0
    due = 0
    subscribed = False
    try:
        while True:
            for cmd in pending:
                c = cmd.get("cmd")
                if c == "pose":
                    pose = {k: float(v) for k, v in cmd["pose"].items()}
                    seq = int(cmd["seq"])
                    due = max(int(cmd.get("not_before_ns") or 0), time.monotonic_ns())
                elif c == "stop":
                    pose = None
                    _say({"stopped": seq, "last_ns": last_ns, "sent": sent,
                          "dropped": dropped})
                elif c == "quit":
                    return 0
            pending = []
            if inp.eof:
                return 0
            if not subscribed:
                while sock.getsockopt(zmq.EVENTS) & zmq.POLLIN:
                    sock.recv(zmq.NOBLOCK)
                    subscribed = True
            now = time.monotonic_ns()
            if pose is not None and subscribed and now >= due:
                stamp = time.monotonic_ns()
                data = pack({"v": 1, "seq": seq, "t": 0.0, "stamp_ns": stamp, **pose,
                             "mode": "ready"})
                seq += 1
                try:
                    sock.send(data, zmq.NOBLOCK)
                    sent += 1
                except zmq.ZMQError:  # Again (HWM): counted; the bridge counts the seq gap
                    dropped += 1
                last_ns = stamp
                due += period_ns
                if due <= now:  # late (a stall): the next one a period from now, no burst
                    due = now + period_ns
                now = time.monotonic_ns()
            if not subscribed:  # looked for again soon (ZMQ's fd is edge-triggered: not here)
                wait: float | None = 0.005 if pose is not None else 0.05
            elif pose is not None:
                wait = max(due - now, 0) / 1e9
            else:
                wait = None
            ready = select.select([0], [], [], wait)[0]
            if 0 in ready:
                pending = inp.read()
    finally:
        sock.close(linger=0)
        ctx.term()


if __name__ == "__main__":
    sys.exit(main())
