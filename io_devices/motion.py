"""The motion stream: a loop sink that publishes the motion cues of every tick (SPEC §10).

A ZeroMQ PUB socket **connects** to the bridge (which binds), so the simulator can start,
stop and restart while the bridge keeps the platform safe. Each tick sends one single-frame
msgpack map (io_devices/motion_protocol.py, docs/MOTION.md). Sending never blocks the tick:
NOBLOCK, a small send high-water mark (PUB drops silently beyond it; the bridge counts lost
messages from seq gaps) and LINGER 0 for the tick messages.
"""

from __future__ import annotations

import json
import math
import os
import select
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from io_devices.config import DeviceConfig
from plant import channels as ch
from plant.errors import UsageError
from plant.helicopter import Rates
from plant.protocols import Outcome, RunInfo, SinkBase


def cue(frame: np.ndarray, cfg: DeviceConfig, rates: Rates) -> dict[str, float]:
    """The motion cues of one frame: roll = gain phi, lateral = gain (y - centre), and rates.

    phi' = phi_u' + f_dphi' = K_c_phi u + f_dphi'(t), with u the input applied at t_k; the
    lateral rates come straight from the frame (y_dot, y_ddot = K_c_y phi)."""
    m = cfg.motion
    phi_rate = rates.phi_rate(frame)
    return {
        "roll": m.roll_gain * float(frame[ch.PHI]),
        "lateral": m.lateral_gain * (float(frame[ch.Y]) - m.lateral_center_m),
        "roll_rate": m.roll_gain * float(phi_rate),
        "lateral_vel": m.lateral_gain * float(frame[ch.Y_DOT]),
        "lateral_acc": m.lateral_gain * float(frame[ch.Y_DDOT]),
    }


def start_pose(cfg: DeviceConfig) -> dict[str, float]:
    """The cue of a run's tick 0 at rest: where the platform must be when the run starts
    (roll = gain * f_dphi(0), lateral = gain * (0 - centre); rates zero)."""
    from plant.helicopter import Plant

    frame = Plant.from_config(cfg).initial_frame()
    m = cfg.motion
    return {"roll": m.roll_gain * float(frame[ch.PHI]),
            "lateral": m.lateral_gain * (float(frame[ch.Y]) - m.lateral_center_m),
            "roll_rate": 0.0, "lateral_vel": 0.0, "lateral_acc": 0.0}


def handover_gap_s(bridge_rate_hz: float) -> float:
    """When no bridge answers on the control socket: the silence between the last message of
    one sender and the first of the other when the stream changes hands (the ready process
    and the run's ticks), longer than one bridge tick plus 2 ms for the transport, so a
    bridge that is not stalled has drained the one before the other arrives."""
    return 1.5 / bridge_rate_hz + 0.002


class _StateChannel:
    """What the simulator knows of the bridge's state, from whichever channel tells it: the
    last status (state, reason, the bridge's tick) and when it came. No status for
    ``SILENT_S``: the state is unknown (None), said with ``silent_reason``."""

    SILENT_S = 1.0
    silent_reason = "no answer"

    def __init__(self) -> None:
        import zmq

        self._zmq = zmq
        self.sock = None
        self.state: str | None = None
        self.reason = ""
        self.tick: int | None = None  # the bridge's tick at its last status
        self.last_answer = -math.inf

    def _take(self, raw: bytes) -> bool:
        """One status (the JSON of the bridge's ``_status``); False when it is not one."""
        try:
            st = json.loads(raw)
        except ValueError:
            return False
        if not isinstance(st, dict) or not isinstance(st.get("state"), str):
            return False
        self.state = st["state"]
        self.reason = str(st.get("reason") or "")
        tick = st.get("tick")
        self.tick = tick if isinstance(tick, int) and not isinstance(tick, bool) else None
        self.last_answer = time.monotonic()
        return True

    def _check_silence(self, now: float) -> None:
        if self.state is not None and now - self.last_answer > self.SILENT_S:
            # a bridge that stopped telling is not a platform known to track
            self.state = None
            self.reason = f"{self.silent_reason} for {self.SILENT_S:g} s"

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close(linger=0)
            self.sock = None


class PlatformLink(_StateChannel):
    """The bridge's control socket (REQ ``status``), asked from the simulator's side: blocking
    with a timeout while a run is being prepared, and one request in flight at a time during a
    run (``poll``: never waits), so the platform's state follows the run without costing a
    tick anything."""

    def __init__(self, ctx, endpoint: str) -> None:
        super().__init__()
        self.ctx, self.endpoint = ctx, endpoint
        self._sent_at: float | None = None
        self._open()

    def _open(self) -> None:
        if self.sock is not None:
            self.sock.close(linger=0)
        self.sock = self.ctx.socket(self._zmq.REQ)
        self.sock.setsockopt(self._zmq.LINGER, 0)
        self.sock.connect(self.endpoint)
        self._sent_at = None

    def ask(self, timeout_s: float) -> str | None:
        """The bridge's state now, or None when it does not answer within ``timeout_s``."""
        if self._sent_at is None:
            self.sock.send(b"status")
            self._sent_at = time.monotonic()
        if self.sock.poll(int(timeout_s * 1000)):
            self._take(self.sock.recv())
            self._sent_at = None
            return self.state
        self._open()  # a REQ socket without its reply cannot send again
        return None

    def settle(self, ticks: int = 2, timeout_s: float = 1.0) -> bool:
        """Wait until the bridge has run ``ticks`` more ticks after the one that answered a
        request sent now: every message sent before this call has then been taken from its
        socket (each tick takes all that came, before it answers). Counted in the bridge's
        ticks, so a stalled bridge is waited for (its stale rule counts ticks too); False
        when it does not answer within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        if self._sent_at is not None:  # a request in flight was sent before: not this one
            if self.ask(max(deadline - time.monotonic(), 0.0)) is None:
                return False
        first: int | None = None
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or self.ask(left) is None or self.tick is None:
                return False
            if first is None:
                first = self.tick
            elif self.tick >= first + ticks:
                return True

    def poll(self, every_s: float = 0.05) -> bool:
        """Never blocks: takes a reply if one came, sends the next request when due; True
        when the state changed."""
        zmq = self._zmq
        before = self.state
        now = time.monotonic()
        if self._sent_at is not None:
            if self.sock.poll(0):
                self._take(self.sock.recv(zmq.NOBLOCK))
                self._sent_at = None
            elif now - self._sent_at > 1.0:
                self._open()  # lost: ask again
        if self._sent_at is None and now - self.last_answer >= every_s:
            try:
                self.sock.send(b"status", zmq.NOBLOCK)
                self._sent_at = now
            except zmq.ZMQError:
                self._open()
        self._check_silence(now)
        return self.state != before


class StatusStream(_StateChannel):
    """The bridge's status stream (``bridge.status``, PUB at 10 Hz and at every change),
    subscribed from a simulator on another host, where the loopback control socket cannot be
    reached; the same ``ask``/``poll`` as ``PlatformLink``. CURVE with the simulator's keys
    when they are configured."""

    silent_reason = "no status"

    def __init__(self, ctx, endpoint: str, keys: tuple[bytes, bytes, bytes] | None) -> None:
        super().__init__()
        zmq = self._zmq
        self.endpoint = endpoint
        sock = ctx.socket(zmq.SUB)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.MAXMSGSIZE, 4096)
        sock.setsockopt(zmq.CONFLATE, 1)  # only the newest status matters
        sock.setsockopt(zmq.SUBSCRIBE, b"")
        if keys is not None:
            sock.curve_publickey, sock.curve_secretkey, sock.curve_serverkey = keys
        sock.connect(endpoint)
        self.sock = sock

    def _drain(self) -> bool:
        got = False
        while True:
            try:
                raw = self.sock.recv(self._zmq.NOBLOCK)
            except self._zmq.Again:
                return got
            got = self._take(raw) or got

    def ask(self, timeout_s: float) -> str | None:
        """The state in the next status to arrive within ``timeout_s``, or None."""
        end = time.monotonic() + timeout_s
        while True:
            if self._drain():
                return self.state
            left = end - time.monotonic()
            if left <= 0 or not self.sock.poll(int(left * 1000) + 1):
                if not self._drain():
                    return None
                return self.state

    def settle(self, ticks: int = 2, timeout_s: float = 1.0) -> bool:
        """Not on a stream: its 10 Hz statuses cannot say that the bridge has taken a message
        sent now (``PlatformLink.settle`` asks and waits for the answer's tick); False at
        once, so a hand-over between the two senders keeps its time-based gap."""
        return False

    def poll(self, every_s: float = 0.05) -> bool:
        """Never blocks: takes what came; True when the state changed (to None after
        ``SILENT_S`` without a status)."""
        before = self.state
        self._drain()
        self._check_silence(time.monotonic())
        return self.state != before


def platform_link(ctx, cfg: DeviceConfig) -> PlatformLink | StatusStream:
    """How the simulator learns the platform's state: the bridge's status stream where
    ``motion.status`` names it (another host), else the bridge's loopback control socket."""
    m = cfg.motion
    if not m.status:
        return PlatformLink(ctx, cfg.bridge.control)
    keys = None
    if m.curve_secret_key and m.curve_server_key:
        pub, sec = _load_key(m.curve_secret_key, "motion.curve_secret_key", True)
        server, _ = _load_key(m.curve_server_key, "motion.curve_server_key", False)
        keys = (pub, sec, server)
    return StatusStream(ctx, m.status, keys)


def status_where(cfg: DeviceConfig) -> str:
    """Where the platform's state is asked, for messages: the endpoint and its key."""
    if cfg.motion.status:
        return f"{cfg.motion.status} (motion.status)"
    return f"{cfg.bridge.control} (bridge.control)"


def _load_key(path: str, what: str, secret: bool) -> tuple[bytes, bytes | None]:
    import zmq.auth

    p = Path(path)
    try:
        public, sec = zmq.auth.load_certificate(p)
    except (OSError, ValueError) as exc:
        raise UsageError(f"{what} {path}: cannot read a CURVE key: {exc}") from None
    if secret and not sec:
        raise UsageError(f"{what} {path}: holds no secret key (use the *.key_secret file)")
    return public, sec


#: Said once per process: the start pose's stream did not get real-time priority.
_READY_WARNED: list[str] = []


class ReadyStream:
    """The parent's side of ``python -m io_devices.ready_stream``: the process that streams a
    pose as ``ready`` at 100 Hz between runs, outside this interpreter and its lock (see that
    module for why and for the pipe's protocol).

    ``start`` hands it the pose and the ``seq`` to go on from; ``stop`` returns the next
    ``seq`` and the stamp of its last message once it has sent its last one, so the caller's
    own stream continues the same ``seq`` (one stream, as the bridge sees it). If the parent
    dies, its end of the pipe closes and the stream stops: the bridge fades.
    """

    PERIOD_S = 0.01
    #: How long the process may take to come up (an interpreter start on a loaded machine).
    UP_TIMEOUT_S = 15.0
    #: How long ``stop`` waits for the answer before it kills the process (it streams on
    #: meanwhile: a slow answer delays the run's start, it leaves no silence).
    STOP_TIMEOUT_S = 5.0

    def __init__(self, endpoint: str, *, hwm: int, priority: int,
                 curve: dict[str, str] | None) -> None:
        root = str(Path(__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            [root, *([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])])
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "io_devices.ready_stream"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=None, env=env, close_fds=True,
            start_new_session=True,  # the terminal's Ctrl-C is the parent's
        )
        self._buf = b""
        self.seq0 = 0
        self.started_ns = 0
        self.streaming = False
        self.priority = ""
        self.sent = self.dropped = 0  # the process's counts at its last stop
        self._write({"endpoint": endpoint, "hwm": hwm, "priority": priority,
                     "period_s": self.PERIOD_S, "curve": curve})
        up = self._answer(self.UP_TIMEOUT_S)
        if not up or not up.get("up"):
            self.kill()
            why = (up or {}).get("error") or "no answer"
            raise UsageError(f"--motion {endpoint}: the start pose's stream (a process of its "
                             f"own, io_devices/ready_stream.py) did not start: {why}")
        self.priority = str(up.get("priority"))
        if priority > 0 and not self.priority.startswith("SCHED_FIFO") and not _READY_WARNED:
            _READY_WARNED.append(self.priority)
            print(f"lrsim: warning: the start pose's stream between runs runs at "
                  f"{self.priority}: on a busy machine it may fall silent and fade the "
                  "platform (`lrsim preflight`)", file=sys.stderr, flush=True)

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def _write(self, obj: dict) -> bool:
        try:
            os.write(self.proc.stdin.fileno(), (json.dumps(obj) + "\n").encode())
            return True
        except (OSError, ValueError):  # it died (a broken pipe) or was closed
            return False

    def _answer(self, timeout_s: float) -> dict | None:
        fd = self.proc.stdout.fileno()
        deadline = time.monotonic() + timeout_s
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                return None
            data = os.read(fd, 4096)
            if not data:
                return None
            self._buf += data
        line, self._buf = self._buf.split(b"\n", 1)
        try:
            obj = json.loads(line)
        except ValueError:
            return None
        return obj if isinstance(obj, dict) else None

    def start(self, pose: dict[str, float], seq: int, not_before_ns: int = 0) -> bool:
        """Stream ``pose`` with seq ``seq`` on, the first message not before
        ``not_before_ns`` (CLOCK_MONOTONIC). False: the process is gone."""
        self.seq0, self.started_ns = seq, time.monotonic_ns()
        self.streaming = self._write({"cmd": "pose", "pose": pose, "seq": seq,
                                      "not_before_ns": not_before_ns})
        return self.streaming

    def stop(self) -> tuple[int, int]:
        """Stop the stream; (the next seq, the stamp of its last message, 0 for none) once
        it will send nothing more. A process that does not answer is killed, and the seq
        goes on from the most it can have sent (it never sends faster than its period)."""
        if not self.streaming:
            return self.seq0, 0
        self.streaming = False
        if self._write({"cmd": "stop"}):
            ans = self._answer(self.STOP_TIMEOUT_S)
            if ans is not None and "stopped" in ans:
                self.sent = int(ans.get("sent") or 0)
                self.dropped = int(ans.get("dropped") or 0)
                return int(ans["stopped"]), int(ans.get("last_ns") or 0)
        elapsed = (time.monotonic_ns() - self.started_ns) / 1e9
        self.kill()
        return self.seq0 + int(elapsed / self.PERIOD_S) + 2, time.monotonic_ns()

    def kill(self) -> None:
        if self.alive:
            self.proc.kill()
        self.proc.wait(5)
        self._close_pipes()

    def close(self) -> None:
        """Stop and end the process (quit, then the end of its stdin)."""
        if self.alive:
            self._write({"cmd": "quit"})
            self._close_pipes()
            try:
                self.proc.wait(2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._close_pipes()

    def _close_pipes(self) -> None:
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                if f is not None:
                    f.close()
            except OSError:
                pass


class MotionPublisher(SinkBase):
    """Loop sink: one motion message per tick to the bridge at ``endpoint``.

    ``hold`` once at start (the run has not begun), ``run`` every tick, ``end`` once when the
    stream stops; a prepared stream sends ``ready`` (the start pose) before tick 0 and between
    runs instead, from a process of its own (``ReadyStream``). ``rt_priority``: that
    process's SCHED_FIFO priority (None: the config's ``timing.rt_priority``).

    By default the stream stops when the run's sink is closed. With
    ``persistent=True`` (one stream over several runs, e.g. a lab session) closing a run sends
    ``hold`` and keeps the socket; ``shutdown()`` sends ``end`` and closes it. Pose values of
    hold/end messages are the last ones sent; the bridge never moves to them. CURVE keys come
    from ``cfg.motion`` (curve_secret_key, curve_server_key).
    """

    def __init__(
        self, endpoint: str | None, cfg: DeviceConfig, *, persistent: bool = False,
        rt_priority: int | None = None,
    ) -> None:
        import zmq

        from io_devices.motion_protocol import endpoint_error

        self.cfg = cfg
        self.persistent = persistent
        self.endpoint = endpoint or cfg.motion.endpoint
        problem = endpoint_error(self.endpoint, bind=False)
        if problem:
            raise UsageError(f"--motion {self.endpoint}: {problem}")
        self._rates = Rates(cfg)
        self._zmq = zmq
        self.seq = 0
        self.sent = 0
        self.dropped = 0
        self.send_ns: list[int] = []
        self._last = {k: 0.0 for k in ("roll", "lateral", "roll_rate", "lateral_vel",
                                       "lateral_acc")}
        self._t = 0.0
        self._ended = False
        self._subscribed = False
        self.connected = False
        self._ctx = zmq.Context()
        # XPUB is PUB that also hears subscriptions: ``start`` can wait (before the first
        # tick) until the bridge is connected, so a run's first messages are not lost.
        sock = self._ctx.socket(zmq.XPUB)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.SNDHWM, cfg.motion.send_hwm)
        m = cfg.motion
        if bool(m.curve_secret_key) != bool(m.curve_server_key):
            self._ctx.destroy(linger=0)
            raise UsageError(
                "motion.curve_secret_key and motion.curve_server_key: give both or neither"
            )
        self.curve = bool(m.curve_secret_key)
        self._curve_keys: dict[str, str] | None = None
        if self.curve:
            try:
                pub, sec = _load_key(m.curve_secret_key, "motion.curve_secret_key", True)
                server, _ = _load_key(m.curve_server_key, "motion.curve_server_key", False)
            except UsageError:
                self._ctx.destroy(linger=0)
                raise
            sock.curve_publickey = pub
            sock.curve_secretkey = sec
            sock.curve_serverkey = server
            self._curve_keys = {"public": pub.decode(), "secret": sec.decode(),
                                "server": server.decode()}
        try:
            sock.connect(self.endpoint)
        except zmq.ZMQError as exc:
            self._ctx.destroy(linger=0)
            raise UsageError(f"--motion {self.endpoint}: {exc}") from None
        self._sock = sock
        self._pack = msgpack.Packer(use_bin_type=True).pack
        # pre-positioning (``prepare``): the start pose streamed as "ready" between runs, by
        # a process of its own (``ReadyStream``); one stream with this one's: seq goes on
        self.link: PlatformLink | StatusStream | None = None
        self.ready_pose: dict[str, float] | None = None
        self.ready_s: float | None = None
        timing = getattr(cfg, "timing", None)
        self.ready_priority = int(rt_priority if rt_priority is not None
                                  else getattr(timing, "rt_priority", 0))
        self._ready: ReadyStream | None = None
        self._ready_on = False
        self._ready_streamed: dict[str, float] | None = None
        self._last_send_ns = 0  # stamp of this process's last message
        self._sent_own = False  # this process sent since the ready process last streamed
        bridge = getattr(cfg, "bridge", None)
        self.handover_ns = int(handover_gap_s(getattr(bridge, "rate_hz", 200.0)) * 1e9)
        self._info: RunInfo | None = None
        self.platform_changes: list[list] = []
        self.left_tracking = False

    # --- pre-positioning and readiness (docs/MOTION.md, "Before a run")
    def prepare(self, cfg: DeviceConfig, timeout_s: float) -> float:
        """Before tick 0: stream the run's start pose ("ready") until the bridge reports that
        it is TRACKING it; the seconds it took. No bridge answering, a FAULT, or no TRACKING
        within ``timeout_s``: a ``UsageError`` (the run does not start)."""
        control = cfg.bridge.control
        where = status_where(cfg)
        self._open_link(cfg)
        self.ready_pose = start_pose(cfg)
        self.wait_connected(cfg.motion.connect_wait_s)
        self._start_ready()
        t0 = time.monotonic()
        answered = False
        state = None
        while True:
            state = self.link.ask(0.25)
            answered = answered or state is not None
            if state == "TRACKING":
                self.ready_s = time.monotonic() - t0
                return self.ready_s
            if state == "FAULT":
                raise UsageError(f"--motion: the platform is in FAULT ({self.link.reason}); "
                                 f"reset it at the bridge ('reset' on {control})")
            waited = time.monotonic() - t0
            if not answered and waited > min(3.0, timeout_s):
                raise UsageError(f"--motion: no bridge answers on {where};"
                                 " start lrsim bridge first")
            if waited > timeout_s:
                raise UsageError(f"--motion: the platform did not reach the run's start pose "
                                 f"within {timeout_s:g} s (bridge {state}: {self.link.reason})")

    def platform_state(self, timeout_s: float = 0.25) -> tuple[str | None, str]:
        """The bridge's state and its reason now, asked on its control socket (between runs:
        the trigger screen and the experimenter's console); (None, "") when it does not
        answer within ``timeout_s``."""
        state = self._open_link(self.cfg).ask(timeout_s)
        return state, (self.link.reason if state is not None else "")

    def _open_link(self, cfg: DeviceConfig) -> PlatformLink | StatusStream:
        """The channel the platform's state comes from (``platform_link``), opened once."""
        if self.link is None:
            self.link = platform_link(self._ctx, cfg)
        return self.link

    def pre_position(self, cfg: DeviceConfig) -> None:
        """Stream the start pose of the run ``cfg`` describes now, without waiting for the
        bridge (a session's trigger screen: the platform engages while the subject gets
        ready; ``prepare`` then finds it TRACKING)."""
        self._open_link(cfg)
        self.ready_pose = start_pose(cfg)
        self.wait_connected(cfg.motion.connect_wait_s)
        self._start_ready()

    def _start_ready(self) -> None:
        """Stream ``ready_pose`` from the ready process (only between runs: the loop's own
        messages never overlap it, ``_halt_ready`` hands the stream back). It starts once the
        bridge has taken this process's last message (``_settle``; with no bridge answering,
        ``handover_ns`` after it), so the bridge sees one stream in seq order."""
        alive = self._ready is not None and self._ready.alive
        if self._ready_on and alive and self._ready_streamed == self.ready_pose:
            return
        if self._ready_on:  # another pose: the same process, so no handover gap is needed
            self._halt_ready(wait=False)
        if self._ready is not None and not self._ready.alive:
            self._ready.close()
            self._ready = None
        if self._ready is None:
            self._ready = ReadyStream(self.endpoint, hwm=self.cfg.motion.send_hwm,
                                      priority=self.ready_priority, curve=self._curve_keys)
        pose = dict(self.ready_pose or {})
        not_before = 0
        if self._sent_own:  # this process sent since: the bridge takes its last one first
            self._sent_own = False
            if not self._settle():
                not_before = self._last_send_ns + self.handover_ns
        self._ready.start(pose, self.seq, not_before)
        self._ready_on = True
        self._ready_streamed = pose
        self._last = pose
        self._t = 0.0

    def _halt_ready(self, wait: bool = True) -> None:
        """Take the stream back from the ready process: once it has sent its last, its seq
        goes on here; with ``wait``, once the bridge has taken that last one (about three
        bridge ticks)."""
        if not self._ready_on:
            return
        self._ready_on = False
        assert self._ready is not None
        seq, last_ns = self._ready.stop()
        self.seq = max(self.seq, seq)
        if wait and last_ns and not self._settle():
            left = last_ns + self.handover_ns - time.monotonic_ns()
            if left > 0:  # no bridge answering: at least a gap longer than its tick
                time.sleep(left / 1e9)

    def _settle(self) -> bool:
        """Wait until the bridge has taken every message sent so far (``PlatformLink.settle``)
        before the other sender goes on: two sockets, and ZMQ keeps no order between them."""
        return self.link is not None and self.link.settle(2, 1.0)

    def before_first_tick(self) -> None:
        """The loop, once every sink has started, just before its clock starts: the start
        pose's stream stops here and this process's ticks take over (the other sinks' starts,
        a window's fonts or a recorder's header, ran while it still streamed)."""
        self._halt_ready()

    # --- the sink protocol
    def start(self, run: RunInfo) -> None:
        self._info = run
        self.platform_changes = []
        self.left_tracking = False
        if self.ready_pose is not None:  # prepared: the platform tracks the start pose now
            # the start pose keeps streaming until tick 0 (``on_frame``): the other sinks'
            # starts (a window's fonts, a recorder's header) must not leave the bridge a
            # silence longer than its stale gap, which would fade the platform at the start
            self.connected = self._subscribed
            if self.link is not None:
                self.platform_changes.append([0, self.link.state, self.link.reason])
            return
        self.connected = self.wait_connected(self.cfg.motion.connect_wait_s)
        self._send("hold")

    def wait_connected(self, timeout_s: float) -> bool:
        """Wait (outside the ticks) up to ``timeout_s`` for the bridge's subscription."""
        zmq = self._zmq
        if self._subscribed:
            return True
        if self._sock.poll(int(timeout_s * 1000), zmq.POLLIN):
            try:
                while True:
                    self._sock.recv(zmq.NOBLOCK)
                    self._subscribed = True
            except zmq.Again:
                pass
        return self._subscribed

    def on_frame(self, k: int, frame: np.ndarray) -> None:
        if self._ready_on:  # a loop that called no ``before_first_tick``: it ends here
            self._halt_ready()
        self._last = cue(frame, self.cfg, self._rates)
        self._t = float(frame[ch.T])
        self._send("run")
        link = self.link
        if link is not None and link.poll():  # the platform's state changed: an event
            before = self.platform_changes[-1][1] if self.platform_changes else None
            self.platform_changes.append([k, link.state, link.reason])
            if before == "TRACKING":
                self.left_tracking = True
            if self._info is not None and self._info.post is not None:
                self._info.post("platform", {"state": link.state, "reason": link.reason})

    def after_last_tick(self) -> None:
        """The run's ticks are over: a persistent, prepared stream hands back to its start
        pose at once (the recorder's footer and the window close after this, and must not
        leave the bridge a silence)."""
        if self.persistent and self.ready_pose is not None and self._sock is not None:
            self._start_ready()

    def stats(self) -> dict[str, Any]:
        ready = self._ready
        out: dict[str, Any] = {  # the start pose's messages too (up to its last hand-over)
            "motion_sent": self.sent + (ready.sent if ready is not None else 0),
            "motion_dropped": self.dropped + (ready.dropped if ready is not None else 0),
            "motion_connected": self.connected,
        }
        if self.link is not None:
            if self._ready is not None:
                out["platform_ready_stream"] = self._ready.priority
            out.update({"platform_ready_s": self.ready_s,
                        "platform_states": self.platform_changes,
                        "platform_left_tracking": self.left_tracking})
        return out

    def close(self, outcome: Outcome | None = None) -> None:
        """End of a run: ``hold`` if persistent, else the end of the stream."""
        if self._sock is None:
            return
        if self.persistent:
            if self.ready_pose is not None:  # between runs: hold the start pose, not neutral
                self._start_ready()
            else:
                self._send("hold")
            return
        self.shutdown()

    def hold(self) -> None:
        """A ``hold`` message now (between runs of a persistent stream): the start pose's
        stream, if on, stops first."""
        if self._sock is not None:
            self._halt_ready()
            self._send("hold")

    def shutdown(self) -> None:
        """``end`` once, then close the socket (waits at most 100 ms for it to leave)."""
        if self._sock is None:
            return
        self._halt_ready()
        if self._ready is not None:
            self._ready.close()
            self._ready = None
        if self.link is not None:
            self.link.close()
            self.link = None
        if not self._ended:
            self._send("end")
            self._ended = True
        # give the one "end" message a moment to leave; the ticks are over
        self._sock.close(linger=100)
        self._ctx.term()
        self._sock = None

    # --- sending
    def message(self, mode: str) -> dict[str, Any]:
        """The next message (seq not yet consumed); public for tests and the bench."""
        return {
            "v": 1,
            "seq": self.seq,
            "t": self._t,
            "stamp_ns": time.monotonic_ns(),
            **self._last,
            "mode": mode,
        }

    def _send(self, mode: str) -> None:
        msg = self.message(mode)
        data = self._pack(msg)
        self._last_send_ns = msg["stamp_ns"]
        self._sent_own = True
        self.seq += 1
        try:
            self._sock.send(data, self._zmq.NOBLOCK)
            self.sent += 1
        except self._zmq.ZMQError:  # Again (HWM) or a closing context: never into the tick
            self.dropped += 1
