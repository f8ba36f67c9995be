"""The motion stream: a loop sink that publishes the motion cues of every tick (SPEC §10).

A ZeroMQ PUB socket **connects** to the bridge (which binds), so the simulator can start,
stop and restart while the bridge keeps the platform safe. Each tick sends one single-frame
msgpack map (io_devices/motion_protocol.py, docs/MOTION.md). Sending never blocks the tick:
NOBLOCK, a small send high-water mark (PUB drops silently beyond it; the bridge counts lost
messages from seq gaps) and LINGER 0 for the tick messages.
"""

from __future__ import annotations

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

        self.cfg = cfg
        self.persistent = persistent
        self.endpoint = endpoint or cfg.motion.endpoint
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

    # --- the sink protocol
    def start(self, run: RunInfo) -> None:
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
        self._last = cue(frame, self.cfg, self._rates)
        self._t = float(frame[ch.T])
        self._send("run")

    def stats(self) -> dict[str, Any]:
        return {
            "motion_sent": self.sent,
            "motion_dropped": self.dropped,
            "motion_connected": self.connected,
        }

    def close(self, outcome: Outcome | None = None) -> None:
        """End of a run: ``hold`` if persistent, else the end of the stream."""
        if self._sock is None:
            return
        if self.persistent:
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
