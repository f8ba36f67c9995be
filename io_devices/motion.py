"""The motion stream: a loop sink that publishes the motion cues of every tick (SPEC §10).

A ZeroMQ PUB socket **connects** to the bridge (which binds), so the simulator can start,
stop and restart while the bridge keeps the platform safe. Each tick sends one single-frame
msgpack map (io_devices/motion_protocol.py, docs/MOTION.md). Sending never blocks the tick:
NOBLOCK, a small send high-water mark (PUB drops silently beyond it; the bridge counts lost
messages from seq gaps) and LINGER 0 for the tick messages.
"""

from __future__ import annotations

import math
import threading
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


class PlatformLink:
    """The bridge's control socket (REQ ``status``), asked from the simulator's side: blocking
    with a timeout while a run is being prepared, and one request in flight at a time during a
    run (``poll``: never waits), so the platform's state follows the run without costing a
    tick anything. No answer for ``SILENT_S``: the state is unknown (None)."""

    SILENT_S = 1.0

    def __init__(self, ctx, endpoint: str) -> None:
        import zmq

        self._zmq = zmq
        self.ctx, self.endpoint = ctx, endpoint
        self.sock = None
        self.state: str | None = None
        self.reason = ""
        self.last_answer = -math.inf
        self._sent_at: float | None = None
        self._open()

    def _open(self) -> None:
        if self.sock is not None:
            self.sock.close(linger=0)
        self.sock = self.ctx.socket(self._zmq.REQ)
        self.sock.setsockopt(self._zmq.LINGER, 0)
        self.sock.connect(self.endpoint)
        self._sent_at = None

    def _take(self, reply: bytes) -> None:
        import json

        try:
            st = json.loads(reply)
        except ValueError:
            return
        self.state = st.get("state")
        self.reason = st.get("reason") or ""
        self.last_answer = time.monotonic()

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
        if self.state is not None and now - self.last_answer > self.SILENT_S:
            # a bridge that stopped answering is not a platform known to track
            self.state, self.reason = None, f"no answer for {self.SILENT_S:g} s"
        return self.state != before

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close(linger=0)
            self.sock = None


class StatusStream:
    """The bridge's status stream (``bridge.status``, PUB at 10 Hz and at every change),
    subscribed from a simulator on another host, where the loopback control socket cannot be
    reached; the same ``ask``/``poll`` as ``PlatformLink``. CURVE with the simulator's keys
    when they are configured. No status for ``SILENT_S``: the state is unknown (None)."""

    SILENT_S = 1.0

    def __init__(self, ctx, endpoint: str, keys: tuple[bytes, bytes, bytes] | None) -> None:
        import zmq

        self._zmq = zmq
        self.endpoint = endpoint
        self.state: str | None = None
        self.reason = ""
        self.last_answer = -math.inf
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
        import json

        got = False
        while True:
            try:
                raw = self.sock.recv(self._zmq.NOBLOCK)
            except self._zmq.Again:
                return got
            try:
                st = json.loads(raw)
            except ValueError:
                continue
            if isinstance(st, dict) and isinstance(st.get("state"), str):
                self.state = st["state"]
                self.reason = str(st.get("reason") or "")
                self.last_answer = time.monotonic()
                got = True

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

    def poll(self, every_s: float = 0.05) -> bool:
        """Never blocks: takes what came; True when the state changed (to None after
        ``SILENT_S`` without a status)."""
        before = self.state
        self._drain()
        if self.state is not None and time.monotonic() - self.last_answer > self.SILENT_S:
            self.state, self.reason = None, f"no status for {self.SILENT_S:g} s"
        return self.state != before

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close(linger=0)
            self.sock = None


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


class MotionPublisher(SinkBase):
    """Loop sink: one motion message per tick to the bridge at ``endpoint``.

    ``hold`` once at start (the run has not begun), ``run`` every tick, ``end`` once when the
    stream stops. By default the stream stops when the run's sink is closed. With
    ``persistent=True`` (one stream over several runs, e.g. a lab session) closing a run sends
    ``hold`` and keeps the socket; ``shutdown()`` sends ``end`` and closes it. Pose values of
    hold/end messages are the last ones sent; the bridge never moves to them. CURVE keys come
    from ``cfg.motion`` (curve_secret_key, curve_server_key).
    """

    def __init__(
        self, endpoint: str | None, cfg: DeviceConfig, *, persistent: bool = False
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
        try:
            sock.connect(self.endpoint)
        except zmq.ZMQError as exc:
            self._ctx.destroy(linger=0)
            raise UsageError(f"--motion {self.endpoint}: {exc}") from None
        self._sock = sock
        self._pack = msgpack.Packer(use_bin_type=True).pack
        # pre-positioning (``prepare``): the start pose streamed as "ready" between runs
        self.link: PlatformLink | None = None
        self.ready_pose: dict[str, float] | None = None
        self.ready_s: float | None = None
        self._ready_stop = threading.Event()
        self._ready_thread: threading.Thread | None = None
        self._ready_on = False
        self._send_lock = threading.Lock()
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
        if self.link is None:
            self.link = platform_link(self._ctx, cfg)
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
        if self.link is None:
            self.link = platform_link(self._ctx, self.cfg)
        state = self.link.ask(timeout_s)
        return state, (self.link.reason if state is not None else "")

    def _start_ready(self) -> None:
        """Stream the start pose at 100 Hz from a thread (only between runs: the loop's own
        messages never overlap it, the run's first tick halts it)."""
        if self._ready_on:
            return
        if self._ready_thread is not None:  # halted at a run's tick 0: gone or going
            self._ready_thread.join(2.0)
        self._ready_stop.clear()
        self._ready_on = True

        def stream() -> None:
            while not self._ready_stop.wait(0.01):
                with self._send_lock:  # halted under the lock: no send after the run's first
                    if self._ready_stop.is_set():
                        return
                    self._last = dict(self.ready_pose)
                    self._t = 0.0
                    self._send("ready")

        self._ready_thread = threading.Thread(target=stream, name="lrsim-motion-ready",
                                              daemon=True)
        self._ready_thread.start()

    def _halt_ready(self) -> None:
        """Stop the start pose's stream without waiting for its thread: after this it sends
        nothing (it checks under the same lock), so the run's first tick can call it."""
        with self._send_lock:
            self._ready_stop.set()
        self._ready_on = False

    def _stop_ready(self) -> None:
        self._halt_ready()
        if self._ready_thread is not None:
            self._ready_thread.join(2.0)
            self._ready_thread = None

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
        if self._ready_on:  # the run's first tick: the start pose's stream ends here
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

    def stats(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "motion_sent": self.sent,
            "motion_dropped": self.dropped,
            "motion_connected": self.connected,
        }
        if self.link is not None:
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
        """A ``hold`` message now (between runs of a persistent stream)."""
        if self._sock is not None:
            self._send("hold")

    def shutdown(self) -> None:
        """``end`` once, then close the socket (waits at most 100 ms for it to leave)."""
        if self._sock is None:
            return
        self._stop_ready()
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
        data = self._pack(self.message(mode))
        self.seq += 1
        try:
            self._sock.send(data, self._zmq.NOBLOCK)
            self.sent += 1
        except self._zmq.ZMQError:  # Again (HWM) or a closing context: never into the tick
            self.dropped += 1
