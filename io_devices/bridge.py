"""``lrsim bridge``: the long-running process between the motion stream and the platform.

Its own fixed-rate loop (``bridge.rate_hz``) acts whether or not anything arrives: every tick
it drains the SUB socket (at most ``max_messages_per_tick``), validates each message
(io_devices/motion_protocol.py), steps the pure state machine and limiter
(io_devices/bridge_core.py), commands the platform back-end (io_devices/platforms.py), answers
the control socket and writes one JSON line to the log. The pure logic is tested with a
simulated clock; this file is the I/O around it.

CONFLATE is not used on the SUB socket: the bridge drains every queued message and acts on the
newest valid one, so every piece of junk is seen, validated and counted (a conflating socket
would hide it), and several connections (an old and a restarted simulator) queue fairly.
"""

from __future__ import annotations

import ipaddress
import json
import math
import os
import select
import shutil
import signal
import sys
import time
import traceback
from array import array
from pathlib import Path
from typing import IO, Any

from io_devices.bridge_core import AXES, BridgeCore, CoreSettings, TickOut
from io_devices.bridge_rescue import LastResortFade
from io_devices.motion_protocol import Rejected, StreamValidator, endpoint_error
from io_devices.platforms import DATAGRAM, make_platform
from io_devices.ready_stream import ask_fifo
from plant.errors import UsageError

SERVER = "server"


def endpoint_is_local(endpoint: str) -> bool:
    """True for ipc://, inproc:// and tcp:// on a loopback address or the lo interface."""
    if endpoint.startswith(("ipc://", "inproc://")):
        return True
    if not endpoint.startswith("tcp://"):
        return False
    rest = endpoint[len("tcp://"):]
    host = rest.rsplit(":", 1)[0] if ":" in rest else rest
    host = host.strip("[]")
    if host in ("localhost", "lo"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def make_keys(directory: str, client: str = "simulator") -> dict[str, str]:
    """CURVE key pairs for ``--curve DIR``: the bridge's (server.key, server.key_secret, made
    once), one client pair NAME.key / NAME.key_secret, and the client's public key copied into
    DIR/allowed/ (the allow-list). Existing keys are never overwritten."""
    import zmq.auth

    d = Path(directory)
    if not client.replace("-", "").replace("_", "").isalnum():
        raise UsageError(f"--client {client!r}: use letters, digits, - and _ only")
    if client == SERVER:
        raise UsageError("--client server: that name is the bridge's own key")
    try:
        d.mkdir(parents=True, exist_ok=True)
        allowed = d / "allowed"
        allowed.mkdir(exist_ok=True)
        made = {}
        for name in (SERVER, client):
            if not (d / f"{name}.key_secret").exists():
                zmq.auth.create_certificates(d, name)
            made[name] = str(d / f"{name}.key_secret")
        shutil.copyfile(d / f"{client}.key", allowed / f"{client}.key")
        os.chmod(d / f"{client}.key_secret", 0o600)
        os.chmod(d / f"{SERVER}.key_secret", 0o600)
    except OSError as exc:
        raise UsageError(f"{directory}: cannot write keys: {exc}") from None
    return {
        "server_secret": made[SERVER],
        "server_public": str(d / f"{SERVER}.key"),
        "client_secret": made[client],
        "client_public": str(d / f"{client}.key"),
        "allowed": str(allowed),
    }


def limits_dict(b) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for axis in AXES:
        lim = getattr(b, axis)
        out[axis] = {
            "position": lim.position,
            "velocity": lim.velocity,
            "acceleration": lim.acceleration,
            "jerk": lim.jerk,
        }
    return out


def open_log(path: str) -> IO[str]:
    """The bridge's log, opened to append: an earlier bridge log is kept (the platform's
    safety record is never lost; each run adds its own header, ticks and footer after it) and
    any other file (a run file, a document) is refused, never written over."""
    if str(path) == "":
        raise UsageError("--log: an empty path")
    p = Path(path)
    try:
        if p.is_dir():
            raise UsageError(f"--log {path}: is a folder; name a file")
        torn = False
        if p.exists() and p.stat().st_size > 0:
            with open(p, "rb") as f:
                first = f.readline(1 << 20)
                f.seek(-1, os.SEEK_END)
                torn = f.read(1) != b"\n"  # a kill -9 mid-line
            try:
                head = json.loads(first)
            except ValueError:
                head = None
            if not (isinstance(head, dict) and head.get("kind") == "header" and "bridge" in head):
                raise UsageError(f"--log {path}: exists and is not a bridge log; it is never "
                                 "written over (name another file)")
        log = open(p, "a", encoding="utf-8")  # noqa: SIM115 - closed by _close_log
        if torn:
            log.write("\n")  # the new header starts on its own line
        return log
    except OSError as exc:
        raise UsageError(f"--log {path}: {exc.strerror or exc}") from None


class BridgeProcess:
    """Sockets, platform, log and signals around ``BridgeCore``; ``run`` until parked after a
    stop request (SIGINT, SIGTERM or the control command ``stop``)."""

    def __init__(
        self,
        b,
        *,
        curve_dir: str | None = None,
        insecure: bool = False,
        log_path: str | None = None,
        max_seconds: float | None = None,
        err: IO[str] | None = sys.stderr,
    ) -> None:
        import zmq

        self.b = b
        self.err = err
        self.max_seconds = max_seconds
        for ep, what in ((b.endpoint, "bridge.endpoint"), (b.control, "bridge.control"),
                         (b.status, "bridge.status")):
            if not ep and what == "bridge.status":
                continue
            problem = endpoint_error(ep, bind=True)
            if problem:
                raise UsageError(f"{what} {ep}: {problem}")
        if not endpoint_is_local(b.control):
            raise UsageError(f"bridge.control {b.control}: the control socket must be loopback")
        if not endpoint_is_local(b.endpoint) and not curve_dir and not insecure:
            raise UsageError(
                f"bridge.endpoint {b.endpoint}: not a loopback address; refusing to take "
                "motion commands from the network without --curve DIR (or --insecure)"
            )
        if b.status and not endpoint_is_local(b.status) and not curve_dir and not insecure:
            raise UsageError(
                f"bridge.status {b.status}: not a loopback address; refusing to tell the "
                "network the platform's state without --curve DIR (or --insecure)"
            )
        self.settings = CoreSettings.from_config(b)
        self.core = BridgeCore(self.settings)
        self.validator = StreamValidator(
            b.envelope,
            max_bytes=b.max_message_bytes,
            stale_ns=int(b.stale_ms * 1e6),
            max_age_ns=int(b.max_age_ms * 1e6),
            seq_window=b.max_seq_gap,
        )
        # real time before the ZMQ context exists: its I/O thread inherits the policy; given
        # back at the teardown (a bridge run inside another program, a test, must not leave
        # that program's thread real-time)
        self._old_sched = (os.sched_getscheduler(0), os.sched_getparam(0)) if hasattr(
            os, "sched_getscheduler") else None
        self.priority = ask_fifo(b.rt_priority)
        self.ctx = zmq.Context()
        self._zmq = zmq
        self._status_at = -math.inf
        self.auth = None
        self.curve = False
        self._log: IO[str] | None = None
        self.platform = None
        try:
            self._open_sockets(zmq, curve_dir)
            self.platform = make_platform(b, self.settings.dt)
            if log_path is not None:
                self._log = open_log(log_path)
        except BaseException:
            self._teardown()
            raise
        self.counts = {"received": 0, "auth_failures": 0, "disconnects": 0, "accepted": 0}
        self.overruns = 0
        self.io_errors = 0
        # every valid message's age on arrival (ms, now - stamp_ns: one host's clock), for
        # the log's ticks and the footer's percentiles
        self.arrival_ms = array("d")
        self._arrival: float | None = None
        self._said_reasons: set[str] = set()
        self.multipart_frames = 0  # frames of refused multi-frame messages, drained
        self._reset_said_at = -math.inf  # the operator-reset lines: at most one a second
        self._resets_unsaid = 0
        self._reset_said = ""
        self.k = 0

    def _open_sockets(self, zmq, curve_dir: str | None) -> None:
        b = self.b
        sub = self.ctx.socket(zmq.SUB)
        sub.setsockopt(zmq.LINGER, 0)
        sub.setsockopt(zmq.MAXMSGSIZE, b.max_message_bytes)
        sub.setsockopt(zmq.RCVHWM, 1000)
        sub.setsockopt(zmq.SUBSCRIBE, b"")
        if curve_dir:
            self._setup_curve(zmq, sub, curve_dir)
        self.mon = sub.get_monitor_socket(
            zmq.EVENT_ACCEPTED
            | zmq.EVENT_DISCONNECTED
            | zmq.EVENT_HANDSHAKE_FAILED_AUTH
            | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
            | zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL
        )
        self.sub = sub
        ctl = self.ctx.socket(zmq.REP)
        ctl.setsockopt(zmq.LINGER, 0)
        ctl.setsockopt(zmq.MAXMSGSIZE, 256)
        self.ctl = ctl
        socks = [(sub, b.endpoint, "bridge.endpoint"), (ctl, b.control, "bridge.control")]
        self.status_pub = None
        if b.status:
            pub = self.ctx.socket(zmq.PUB)
            pub.setsockopt(zmq.LINGER, 0)
            pub.setsockopt(zmq.SNDHWM, 10)
            if curve_dir:  # the same server key and allow-list as the motion stream
                pub.curve_publickey, pub.curve_secretkey = self._curve_pair
                pub.curve_server = True
            self.status_pub = pub
            socks.append((pub, b.status, "bridge.status"))
        self.bound: dict[str, str] = {}
        for sock, ep, what in socks:
            try:
                sock.bind(ep)
            except zmq.ZMQError as exc:
                raise UsageError(f"{what} {ep}: cannot bind: {exc}") from None
            # what was bound (port 0 or * picks one: the operator must know which)
            last = sock.getsockopt(zmq.LAST_ENDPOINT)
            self.bound[what] = last.decode() if isinstance(last, bytes) and last else ep

    def _setup_curve(self, zmq, sub, curve_dir: str) -> None:
        import zmq.auth
        from zmq.auth.thread import ThreadAuthenticator

        d = Path(curve_dir)
        secret = d / f"{SERVER}.key_secret"
        allowed = d / "allowed"
        if not secret.is_file():
            raise UsageError(f"--curve {curve_dir}: no {secret.name} (make keys: lrsim bridge "
                             f"keys {curve_dir})")
        if not allowed.is_dir() or not any(allowed.glob("*.key")):
            raise UsageError(f"--curve {curve_dir}: no client keys in {allowed}/")
        try:
            pub, sec = zmq.auth.load_certificate(secret)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--curve {curve_dir}: {secret.name}: {exc}") from None
        if not sec:
            raise UsageError(f"--curve {curve_dir}: {secret.name} holds no secret key")
        self.auth = ThreadAuthenticator(self.ctx)
        self.auth.start()
        self.auth.configure_curve(domain="*", location=str(allowed))
        sub.curve_secretkey = sec
        sub.curve_publickey = pub
        sub.curve_server = True
        self._curve_pair = (pub, sec)
        self.curve = True

    # --- the loop
    def header(self) -> dict[str, Any]:
        import dataclasses

        b = self.b
        return {
            "kind": "header",
            "version": 1,
            "rate_hz": b.rate_hz,
            "endpoint": self.bound.get("bridge.endpoint", b.endpoint),
            "control": self.bound.get("bridge.control", b.control),
            "status": self.bound.get("bridge.status", b.status),
            "platform": b.platform,
            "priority": self.priority,
            "curve": self.curve,
            "limits": limits_dict(b),
            "monitor": dataclasses.asdict(b.monitor),
            "envelope": dataclasses.asdict(b.envelope),
            "bridge": dataclasses.asdict(b),
            "datagram": {"format": DATAGRAM.format, "bytes": DATAGRAM.size},
            "started_unix": time.time(),
        }

    def say(self, text: str) -> None:
        """A line for the operator; a closed terminal or pipe (EPIPE, EIO) must never stop
        the loop that fades the platform, so a failing stderr is dropped."""
        if self.err is None:
            return
        try:
            print(f"lrsim bridge: {text}", file=self.err, flush=True)
        except (OSError, ValueError):
            self.err = None

    def run(self) -> int:
        """The loop until parked after a stop request: 0, or 1 when it leaves from a FAULT at
        neutral. An unexpected error inside the loop ends in the last-resort fade: 3 once the
        platform is at neutral, 4 when the platform itself failed (docs/MOTION.md)."""
        core = self.core

        def on_signal(signum, frame) -> None:
            # every signal only asks for the fade; a second one does not cut it short (and
            # during a last-resort fade nothing listens: that fade finishes too)
            core.request_stop()

        # SIGHUP too: a closed terminal or a dropped ssh session must fade, not kill mid-run
        sigs = [signal.SIGINT, signal.SIGTERM]
        if hasattr(signal, "SIGHUP"):
            sigs.append(signal.SIGHUP)
        old = {s: signal.signal(s, on_signal) for s in sigs}
        self._t0 = time.monotonic()
        self._sent: tuple[int, TickOut] | None = None  # the last pose the platform took
        self._logged_k = -1  # the last tick the loop logged
        self.k = 0
        code = 0
        error = None
        try:
            try:
                code = self._loop()
            except Exception as exc:  # a bug inside the loop: the last resort, not a traceback
                error = exc
                code = self._last_resort(exc)
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            self._footer(code, error)
            self._teardown(quiet=True)
        return code

    def _loop(self) -> int:
        import zmq

        core = self.core
        dt = self.settings.dt
        if self._log:
            self._write(self.header())
        if self.b.rt_priority > 0 and not self.priority.startswith("SCHED"):  # refused
            self.say(f"warning: {self.priority}; the loop may tick late on a busy machine "
                     "(bridge.rt_priority, --rt-priority 0 to ask for nothing)")
        self.say(
            f"listening on {self.bound.get('bridge.endpoint', self.b.endpoint)} (CURVE "
            f"{'on' if self.curve else 'off'}), control "
            f"{self.bound.get('bridge.control', self.b.control)}, "
            + (f"status {self.bound['bridge.status']}, " if self.status_pub is not None
               else "")
            + f"platform {self.b.platform}, "
            f"{self.b.rate_hz:g} Hz; state PARKED"
        )
        stdin_ok = sys.stdin is not None and sys.stdin.isatty()
        said_stop = False
        k = 0
        t0 = self._t0 = self._t_start = time.monotonic()
        self._share_clock(t0)
        feedback = None
        while True:
            deadline = t0 + k * dt
            now = time.monotonic()
            if now < deadline:
                time.sleep(deadline - now)
            elif now - deadline > dt:
                # behind by more than a tick: resynchronise instead of catching up, so
                # the platform never gets a burst of poses (each step stays within the
                # limits per tick; a stall only slows the motion down)
                self.overruns += 1
                t0 = self._t0 = now - k * dt
                self._share_clock(t0)
            t = k * dt
            self.k = k
            # socket trouble is reported and survived: the platform must keep getting
            # commands (a fade) whatever happens to the input side
            results = []
            for part in ("receive", "events", "control"):
                try:
                    if part == "receive":
                        results = self._drain(zmq)
                    elif part == "events":
                        self._events(zmq)
                    else:
                        self._control(zmq)
                except zmq.ZMQError as exc:
                    self.io_errors += 1
                    if self.io_errors <= 10:
                        self.say(f"t={t:.3f} {part}: {exc} (carrying on)")
            if stdin_ok:
                self._stdin()
            out = core.step(t, results, feedback)
            # announced after the step: a signal can land at any moment, and the step
            # that acted on it (possibly ending the loop when parked) must not go unsaid
            if core.stop_requested and not said_stop:
                said_stop = True
                self.say(f"t={t:.3f} stop requested: fading to neutral, then exiting")
            try:
                self.platform.command(k, time.monotonic_ns(), out)
            except Exception as exc:
                raise PlatformFailed("command", exc) from exc
            self._sent = (k, out)
            try:
                feedback = self.platform.feedback()
            except Exception as exc:
                raise PlatformFailed("feedback", exc) from exc
            if out.changed:
                self.say(f"t={t:.3f} {out.changed}")
            self._publish_status(bool(out.changed))
            rejects = self._rejects(t, results)
            if self._log:
                self._tick_line(out, time.monotonic() - t0, feedback, k, rejects)
            self._arrival = None
            self._logged_k = k
            k += 1
            self.k = k
            if core.done:
                break
            if self.max_seconds is not None and t >= self.max_seconds:
                core.request_stop()
        if core.stop_requested and not said_stop:  # a signal after the last check
            self.say(f"t={k * dt:.3f} stop requested: fading to neutral, then exiting")
        if self._resets_unsaid:
            self.say(f"{self._resets_unsaid} more operator resets not shown")
        self.say(f"t={k * dt:.3f} parked; exiting ({core.state})")
        return 1 if core.state == "FAULT" else 0

    def _share_clock(self, t0: float) -> None:
        """Tell the core where bridge time 0 is on CLOCK_MONOTONIC, so it ages each cue by its
        stamp; only with the age check on (``max_age_ms`` > 0: simulator on this host, one
        clock). Off, another host's stamps mean nothing here: the cue ages from its arrival."""
        if self.b.max_age_ms > 0:
            self.core.stamp_origin_ns = int(round(t0 * 1e9))

    # --- the last resort: written apart from the loop, the core and the log writer
    def _last_resort(self, exc: Exception) -> int:
        """Report the error (one line on stderr, a record in the log), then fade the platform
        from the last pose it took to neutral (io_devices/bridge_rescue.py), commanding it
        every tick; when the platform itself raised on a command, nothing can be commanded."""
        dt = 1.0 / self.b.rate_hz
        part = exc.part if isinstance(exc, PlatformFailed) else None
        err = exc.error if isinstance(exc, PlatformFailed) else exc
        k = self._sent[0] + 1 if self._sent else self.k
        t = k * dt
        text = _one_line(err)
        if self._sent and self._sent[0] != self._logged_k:
            # the platform took this pose but the loop failed before logging it
            k_sent, out = self._sent
            self._rescue_log({"kind": "tick", "k": k_sent, "t": out.t, "state": out.state,
                              "roll": out.roll, "lateral": out.lateral,
                              "roll_rate": out.roll_rate, "lateral_vel": out.lateral_vel,
                              "roll_acc": out.roll_acc, "lateral_acc": out.lateral_acc,
                              "roll_cmd": out.roll_cmd, "lateral_cmd": out.lateral_cmd,
                              "logged_by": "last resort"})
        if part == "command":
            self._rescue_say(
                f"t={t:.3f} platform error (command): {text}; the platform cannot be "
                f"commanded: its last command stands; exiting ({EXIT_PLATFORM})"
            )
            self._rescue_log({"kind": "error", "k": k, "t": t, "error": text,
                              "where": "platform.command", "traceback": _trace(err),
                              "action": "none: the platform cannot be commanded",
                              "exit": EXIT_PLATFORM})
            return EXIT_PLATFORM
        where = "platform.feedback" if part == "feedback" else _where(err)
        self._rescue_say(
            f"t={t:.3f} internal error ({where}): {text}; last-resort fade to neutral, then "
            f"exit {EXIT_INTERNAL}"
        )
        self._rescue_log({"kind": "error", "k": k, "t": t, "error": text, "where": where,
                          "traceback": _trace(err), "action": "last-resort fade",
                          "exit": EXIT_INTERNAL})
        try:
            return self._fade(k, feedback=part != "feedback")
        except Exception as exc2:  # the fade's own code failed: nothing more can be done
            self._rescue_say(f"last-resort fade failed: {_one_line(exc2)}; the platform "
                             f"holds its last command; exiting ({EXIT_PLATFORM})")
            return EXIT_PLATFORM

    def _fade(self, k: int, feedback: bool) -> int:
        dt = 1.0 / self.b.rate_hz
        if self._sent:
            last = self._sent[1]
            start = {"roll": (last.roll, last.roll_rate, last.roll_acc),
                     "lateral": (last.lateral, last.lateral_vel, last.lateral_acc)}
        else:  # nothing commanded yet: the platform is where the bridge found it, neutral
            start = {"roll": (0.0, 0.0, 0.0), "lateral": (0.0, 0.0, 0.0)}
        if not all(math.isfinite(x) for pose in start.values() for x in pose):
            self._rescue_say(f"t={k * dt:.3f} last-resort fade: the last pose sent is not a "
                             f"number ({start}); nothing to fade from: its last command "
                             f"stands; exiting ({EXIT_PLATFORM})")
            return EXIT_PLATFORM
        limits = {a: (getattr(self.b, a).position, getattr(self.b, a).velocity,
                      getattr(self.b, a).acceleration, getattr(self.b, a).jerk) for a in AXES}
        fade = LastResortFade(start, limits, dt)
        t0 = self._t0
        while not fade.done:
            deadline = t0 + k * dt
            now = time.monotonic()
            if now < deadline:
                time.sleep(deadline - now)
            elif now - deadline > dt:  # behind: resynchronise, never a burst of poses
                t0 = now - k * dt
            pose = fade.next()
            (rp, rv, ra), (lp, lv, la) = pose["roll"], pose["lateral"]
            out = TickOut(t=k * dt, state="FAULT", roll=rp, roll_rate=rv, roll_acc=ra,
                          lateral=lp, lateral_vel=lv, lateral_acc=la, roll_cmd=0.0,
                          lateral_cmd=0.0, msg_roll=None, msg_lateral=None, msg_t=None,
                          seq=None)
            try:
                self.platform.command(k, time.monotonic_ns(), out)
            except Exception as exc:
                self._rescue_say(
                    f"t={k * dt:.3f} platform error (command) during the last-resort fade: "
                    f"{_one_line(exc)}; its last command stands; exiting ({EXIT_PLATFORM})"
                )
                return EXIT_PLATFORM
            line = {"kind": "tick", "k": k, "t": k * dt, "wall": time.monotonic() - t0,
                    "state": "FAULT", "rescue": True, "roll": rp, "lateral": lp,
                    "roll_rate": rv, "lateral_vel": lv, "roll_acc": ra, "lateral_acc": la}
            if feedback:
                try:
                    fb = self.platform.feedback()
                except Exception:
                    feedback = False
                    fb = None
                if fb is not None:
                    line["platform_roll"] = fb.get("roll")
                    line["platform_lateral"] = fb.get("lateral")
            self._rescue_log(line)
            k += 1
            self.k = k
        self._rescue_say(f"t={k * dt:.3f} last-resort fade: at neutral; exiting "
                         f"({EXIT_INTERNAL})")
        return EXIT_INTERNAL

    def _rescue_say(self, text: str) -> None:
        """``say`` without its assumptions: anything a dead stderr raises is dropped."""
        try:
            if self.err is not None:
                print(f"lrsim bridge: {text}", file=self.err, flush=True)
        except Exception:
            self.err = None

    def _rescue_log(self, obj: dict) -> None:
        """One log line without ``_write``: any failure ends logging, never the fade."""
        if self._log is None:
            return
        try:
            self._log.write(json.dumps(obj, separators=(",", ":"), allow_nan=True,
                                       default=repr) + "\n")
        except Exception:
            self._log = None

    def _footer(self, code: int, error: Exception | None) -> None:
        if self._log is None:
            return
        try:
            foot = {
                "kind": "footer",
                "ticks": self.k,
                "state": "FAULT" if error is not None else self.core.state,
                "exit": code,
                "overruns": self.overruns,
                "io_errors": self.io_errors,
                **self._counters(),
                "reasons": dict(self.validator.reasons),
                "arrival_age_ms": _percentiles(self.arrival_ms),
                "multipart_frames": self.multipart_frames,
                **(self.platform.stats() if self.platform else {}),
            }
            if error is not None:
                foot["error"] = _one_line(error.error if isinstance(error, PlatformFailed)
                                          else error)
        except Exception as exc:  # whatever broke the loop may break the counters too
            foot = {"kind": "footer", "ticks": self.k, "state": "FAULT", "exit": code,
                    "footer_error": _one_line(exc)}
        self._rescue_log(foot)

    def _drain(self, zmq) -> list:
        results = []
        sub = self.sub
        check = self.validator.check
        for _ in range(self.b.max_messages_per_tick):
            try:
                data = sub.recv(zmq.NOBLOCK, copy=True)
            except zmq.Again:
                break
            self.counts["received"] += 1
            if sub.getsockopt(zmq.RCVMORE):
                # the protocol is one frame a message: a multi-frame one is junk as a whole
                # (never a frame of it taken as a message); its other frames are drained
                frames = 1
                while sub.getsockopt(zmq.RCVMORE):
                    sub.recv(zmq.NOBLOCK, copy=False)
                    frames += 1
                self.multipart_frames += frames - 1
                results.append(self.validator.refuse(
                    "multipart", f"{frames} frames (the protocol is one frame a message)"))
                continue
            now = time.monotonic_ns()
            r = check(data, now)
            results.append(r)
            if not isinstance(r, Rejected):  # its age on arrival: the transport's latency
                self._arrival = (now - r.stamp_ns) * 1e-6
                self.arrival_ms.append(self._arrival)
        return results

    def _events(self, zmq) -> None:
        from zmq.utils.monitor import recv_monitor_message

        for _ in range(100):
            try:
                ev = recv_monitor_message(self.mon, zmq.NOBLOCK)
            except zmq.Again:
                return
            e = ev["event"]
            if e == zmq.EVENT_ACCEPTED:
                self.counts["accepted"] += 1
            elif e == zmq.EVENT_DISCONNECTED:
                self.counts["disconnects"] += 1
            else:
                self.counts["auth_failures"] += 1

    def _control(self, zmq) -> None:
        for _ in range(10):
            try:
                req = self.ctl.recv(zmq.NOBLOCK)
            except zmq.Again:
                return
            cmd = req.decode("utf-8", "replace").strip().lower()
            if cmd == "reset":
                ok, text = self.core.reset()
                reply = {"ok": ok, "message": text}
                self._say_reset(text)
            elif cmd == "status":
                reply = self._status()
            elif cmd == "stop":
                self.core.request_stop()
                reply = {"ok": True, "message": "fading to neutral, then exiting"}
            else:
                reply = {"ok": False, "message": "commands: status, reset, stop"}
            self.ctl.send(json.dumps(reply).encode())

    def _status(self) -> dict[str, Any]:
        """What ``status`` on the control socket answers, and the status stream sends."""
        return {"ok": True, "tick": self.k, "state": self.core.state,
                "reason": self.core.reason, "fault": self.core.fault_reason,
                **self._counters()}

    def _publish_status(self, changed: bool) -> None:
        """The status stream (``bridge.status``): at every change of state and otherwise
        every 0.1 s, so a subscriber on another host knows the state within 0.1 s and can
        tell a silent bridge (no status for a second) from a PARKED one. Never blocks."""
        now = time.monotonic()
        if self.status_pub is None or not (changed or now - self._status_at >= 0.1):
            return
        self._status_at = now
        try:
            self.status_pub.send(json.dumps(self._status()).encode(), self._zmq.NOBLOCK)
        except self._zmq.ZMQError:  # no room (HWM) or closing: the next one carries it
            pass

    def _stdin(self) -> None:
        try:
            ready, _, _ = select.select([sys.stdin], [], [], 0)
        except (OSError, ValueError):
            return
        if ready:
            try:
                line = sys.stdin.readline().strip().lower()
            except (OSError, ValueError):  # the terminal went away (EIO)
                return
            if line in ("r", "reset"):
                ok, text = self.core.reset()
                self._say_reset(text)

    def _say_reset(self, text: str) -> None:
        """An operator reset on stderr: a local client sending resets in a loop must not
        flood the operator's terminal, so the same answer is said at most once a second (the
        rest are counted and said with the next line, and at the exit); a different answer
        (the reset that parks the platform) is always said at once."""
        now = time.monotonic()
        if now - self._reset_said_at < 1.0 and text == self._reset_said:
            self._resets_unsaid += 1  # the same answer again: counted, not said
            return
        more = (f" ({self._resets_unsaid} more resets in between not shown)"
                if self._resets_unsaid else "")
        self._reset_said_at = now
        self._reset_said = text
        self._resets_unsaid = 0
        self.say(f"operator reset: {text}{more}")

    def _counters(self) -> dict[str, Any]:
        v = self.validator
        return {
            **self.counts,
            "valid": v.accepted,
            "rejected": v.rejected,
            "lost": v.lost,
            "streams": v.streams,
        }

    def _rejects(self, t: float, results: list) -> dict[str, int] | None:
        """This tick's rejections by reason; the first of each reason also on stderr."""
        counts: dict[str, int] = {}
        for r in results:
            if isinstance(r, Rejected):
                counts[r.reason] = counts.get(r.reason, 0) + 1
                if r.reason not in self._said_reasons:
                    self._said_reasons.add(r.reason)
                    self.say(f"t={t:.3f} rejected ({r.reason}: {r.detail}); further "
                             f"'{r.reason}' rejections only counted")
        return counts or None

    def _tick_line(self, out: TickOut, wall: float, feedback, k: int,
                   rejects: dict[str, int] | None = None) -> None:
        line = {
            "kind": "tick",
            "k": k,
            "t": out.t,
            "wall": wall,
            "state": out.state,
            "roll": out.roll,
            "lateral": out.lateral,
            "roll_rate": out.roll_rate,
            "lateral_vel": out.lateral_vel,
            "roll_acc": out.roll_acc,
            "lateral_acc": out.lateral_acc,
            "roll_cmd": out.roll_cmd,
            "lateral_cmd": out.lateral_cmd,
            "msg_roll": out.msg_roll,
            "msg_lateral": out.msg_lateral,
            "msg_t": out.msg_t,
            "seq": out.seq,
            "msg_age_ms": None if out.msg_age is None else round(out.msg_age * 1e3, 4),
            # the newest valid message received this tick: its age on arrival (None: none)
            "arrival_age_ms": None if self._arrival is None else round(self._arrival, 4),
            # the tick's instant on CLOCK_MONOTONIC since the start: t, plus what the
            # resynchronisations after overruns shifted the grid by
            "clock": round(out.t + (self._t0 - self._t_start), 6),
            **self._counters(),
        }
        if feedback is not None:
            line["platform_roll"] = feedback["roll"]
            line["platform_lateral"] = feedback["lateral"]
        if out.changed:
            line["event"] = out.changed
        if rejects:
            line["rejects"] = rejects
        self._write(line)
        if k % 20 == 0 and self._log is not None:
            try:
                self._log.flush()
            except OSError as exc:
                self.say(f"log: {exc}; logging stops, the bridge carries on")
                self._log = None

    def _write(self, obj: dict) -> None:
        """One log line; a failing log (disk full) is dropped, never the platform's fade."""
        if self._log is None:
            return
        try:
            self._log.write(json.dumps(obj, separators=(",", ":"), allow_nan=True) + "\n")
        except OSError as exc:
            self.say(f"log: {exc}; logging stops, the bridge carries on")
            try:
                self._log.close()
            except OSError:
                pass
            self._log = None

    def _teardown(self, quiet: bool = False) -> None:
        """Close everything; ``quiet`` (at the end of ``run``): a part that raises is reported
        in one line and the rest still closes, so the exit status stays the documented one."""
        parts = (("log", self._close_log), ("platform", self._close_platform),
                 ("authenticator", self._stop_auth), ("sockets",
                                                      lambda: self.ctx.destroy(linger=0)),
                 ("priority", self._restore_priority))
        for what, close in parts:
            if not quiet:
                close()
                continue
            try:
                close()
            except Exception as exc:
                self._rescue_say(f"closing the {what}: {_one_line(exc)}")

    def _close_log(self) -> None:
        if self._log:
            log, self._log = self._log, None
            log.close()

    def _close_platform(self) -> None:
        if self.platform is not None:
            self.platform.close()

    def _restore_priority(self) -> None:
        if self._old_sched is not None and self.priority.startswith("SCHED"):
            old, self._old_sched = self._old_sched, None
            os.sched_setscheduler(0, old[0], old[1])

    def _stop_auth(self) -> None:
        if self.auth is not None:
            auth, self.auth = self.auth, None
            auth.stop()


#: Exit statuses of ``lrsim bridge`` beyond 0 (parked), 1 (left from a FAULT at neutral) and
#: 2 (bad options or config): an unexpected error inside the loop.
EXIT_INTERNAL = 3  # the last-resort fade brought the platform to neutral
EXIT_PLATFORM = 4  # the platform failed (or the fade could not run): its last command stands


class PlatformFailed(Exception):
    """The platform back-end raised in ``part`` (command or feedback)."""

    def __init__(self, part: str, error: Exception) -> None:
        super().__init__(f"{part}: {error}")
        self.part = part
        self.error = error


def _percentiles(xs) -> dict[str, float | int | None]:
    """n, p50, p99 and max of the messages' ages on arrival (ms); None without any. Only
    meaningful with the simulator on this host (one monotonic clock)."""
    if not len(xs):
        return {"n": 0, "p50": None, "p99": None, "max": None}
    s = sorted(xs)

    def q(p: float) -> float:
        return round(s[min(len(s) - 1, int(round(p * (len(s) - 1))))], 4)

    return {"n": len(s), "p50": q(0.5), "p99": q(0.99), "max": round(s[-1], 4)}


def _one_line(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    return " ".join(text.split())[:300]


def _where(exc: BaseException) -> str:
    """file:line in function of the innermost frame (for the operator's one line)."""
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return "bridge loop"
    f = tb[-1]
    return f"{Path(f.filename).name}:{f.lineno} in {f.name}"


def _trace(exc: BaseException) -> str:
    return "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))


__all__ = ["EXIT_INTERNAL", "EXIT_PLATFORM", "BridgeProcess", "endpoint_is_local", "make_keys"]
