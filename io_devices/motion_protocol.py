"""The motion stream's message (docs/MOTION.md) and its validation, shared by the bridge and
the tests.

One single-frame msgpack map per simulator tick::

    {"v": 1, "seq": int, "t": s, "stamp_ns": int, "roll": rad, "lateral": m,
     "roll_rate": rad/s, "lateral_vel": m/s, "lateral_acc": m/s^2, "mode": "run"|"hold"|"end"}

``decode`` checks one message on its own (it never raises: junk gives a ``Rejected``);
``StreamValidator`` adds what needs memory and a clock: ``seq`` strictly increasing within a
live stream, a new stream (a restarted simulator, ``seq`` from 0 again) accepted only after the
old one has been silent for the stale gap, and the age from ``stamp_ns``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import msgpack

from io_devices.config import Envelope  # the bridge.envelope section: plausible values

VERSION = 1
#: run: a tick's cue; ready: the pose the next run starts from, at rest (the bridge engages to it
#: and tracks it like a run); hold: fade to neutral, stay connected; end: the stream ends.
MODES = ("run", "ready", "hold", "end")
#: The modes the bridge engages on and tracks.
TRACKED = frozenset(("run", "ready"))
#: Numbers carried by every message, with the envelope key that bounds them (None: t).
POSE_KEYS = ("roll", "lateral", "roll_rate", "lateral_vel", "lateral_acc")
KEYS = ("v", "seq", "t", "stamp_ns", *POSE_KEYS, "mode")
_KEYSET = frozenset(KEYS)
#: seq and stamp_ns are unsigned 64-bit at most (msgpack's integer range).
_U64 = (1 << 64) - 1
#: Largest plausible simulation time, s (115 days): beyond it ``t`` is junk.
MAX_T = 1e7


class Message(NamedTuple):
    seq: int
    t: float
    stamp_ns: int
    roll: float
    lateral: float
    roll_rate: float
    lateral_vel: float
    lateral_acc: float
    mode: str


class Rejected(NamedTuple):
    """Why a message was refused: a short machine-readable reason and a detail for the log."""

    reason: str
    detail: str = ""


def encode(msg: Message | dict) -> bytes:
    """The wire form of one message (a msgpack map; floats stay float64)."""
    d = msg._asdict() if isinstance(msg, Message) else dict(msg)
    if "v" not in d:
        d = {"v": VERSION, **d}
    return msgpack.packb(d, use_bin_type=True)


def _number(d: dict, key: str) -> float | Rejected:
    x = d[key]
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return Rejected("type", f"{key} is {type(x).__name__}, not a number")
    xf = float(x) if isinstance(x, float) or abs(x) < 1 << 53 else math.inf
    if not math.isfinite(xf):
        return Rejected("not_finite", f"{key} = {x!r}")
    return xf


def decode(data: bytes, envelope: Envelope, max_bytes: int = 512) -> Message | Rejected:
    """One message from the wire, checked on its own. Never raises."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        return Rejected("type", "not bytes")
    if len(data) > max_bytes:
        return Rejected("size", f"{len(data)} bytes > {max_bytes}")
    try:
        d = msgpack.unpackb(
            bytes(data),
            raw=False,
            strict_map_key=True,
            use_list=True,
            max_str_len=64,
            max_bin_len=0,
            max_array_len=0,
            max_map_len=16,
            max_ext_len=0,
        )
    except Exception as exc:  # msgpack raises many types for junk: all mean "not a message"
        return Rejected("msgpack", type(exc).__name__)
    if not isinstance(d, dict):
        return Rejected("type", f"a {type(d).__name__}, not a map")
    keys = set(d)
    if keys != _KEYSET:
        missing = _KEYSET - keys
        if missing:
            return Rejected("keys", "missing " + ",".join(sorted(missing)))
        return Rejected("keys", "unknown " + ",".join(sorted(map(str, keys - _KEYSET))))
    v = d["v"]
    if isinstance(v, bool) or not isinstance(v, int) or v != VERSION:
        return Rejected("version", f"v = {v!r}")
    seq, stamp = d["seq"], d["stamp_ns"]
    for key, val in (("seq", seq), ("stamp_ns", stamp)):
        if isinstance(val, bool) or not isinstance(val, int):
            return Rejected("type", f"{key} is {type(val).__name__}, not an integer")
        if not 0 <= val <= _U64:
            return Rejected("range", f"{key} = {val}")
    mode = d["mode"]
    if not isinstance(mode, str) or mode not in MODES:
        return Rejected("mode", f"mode = {mode!r}")
    t = _number(d, "t")
    if isinstance(t, Rejected):
        return t
    if not 0.0 <= t <= MAX_T:
        return Rejected("range", f"t = {t}")
    vals = []
    for key in POSE_KEYS:
        x = _number(d, key)
        if isinstance(x, Rejected):
            return x
        if abs(x) > getattr(envelope, key):
            return Rejected("envelope", f"{key} = {x:.6g} beyond +-{getattr(envelope, key):g}")
        vals.append(x)
    return Message(seq, t, stamp, *vals, mode)


class StreamValidator:
    """``decode`` plus the checks that need the stream's past and a clock.

    Within a live stream ``seq`` must rise, by at most ``seq_window`` (smaller gaps are counted
    as lost). A stream is live while a valid message arrived within ``stale_ns``; after that any
    ``seq`` starts a new stream — a restarted simulator counts from 0 again and must not be
    locked out, while a replayed old message inside a live stream is refused. The window keeps
    one absurd ``seq`` (2^64 - 1, from a bug or a forger) from becoming the stream's last: since
    only accepted messages move the stored ``seq``, the live stream carries on as if it had never
    come. ``max_age_ns`` (0: off) bounds
    now - stamp_ns, which needs the simulator on the same host (one monotonic clock); a stamp
    from the future beyond ``future_ns`` is refused too.
    """

    def __init__(
        self,
        envelope: Envelope,
        *,
        max_bytes: int = 512,
        stale_ns: int = 100_000_000,
        max_age_ns: int = 50_000_000,
        future_ns: int = 2_000_000,
        seq_window: int = 1000,
    ) -> None:
        self.envelope = envelope
        self.seq_window = seq_window
        self.max_bytes = max_bytes
        self.stale_ns = stale_ns
        self.max_age_ns = max_age_ns
        self.future_ns = future_ns
        self.last_seq: int | None = None
        self.last_valid_ns: int | None = None
        self.streams = 0
        self.accepted = 0
        self.rejected = 0
        self.lost = 0
        self.reasons: dict[str, int] = {}

    def live(self, now_ns: int) -> bool:
        return self.last_valid_ns is not None and now_ns - self.last_valid_ns <= self.stale_ns

    def check(self, data: bytes, now_ns: int) -> Message | Rejected:
        """Validate one message received at ``now_ns`` (monotonic); count the outcome."""
        out = decode(data, self.envelope, self.max_bytes)
        if isinstance(out, Message):
            out = self._stream_checks(out, now_ns)
        if isinstance(out, Rejected):
            self.rejected += 1
            self.reasons[out.reason] = self.reasons.get(out.reason, 0) + 1
        else:
            self.accepted += 1
        return out

    def refuse(self, reason: str, detail: str) -> Rejected:
        """Count a message refused before it could be decoded (a multi-frame message)."""
        self.rejected += 1
        self.reasons[reason] = self.reasons.get(reason, 0) + 1
        return Rejected(reason, detail)

    def _stream_checks(self, m: Message, now_ns: int) -> Message | Rejected:
        if self.max_age_ns > 0:
            age = now_ns - m.stamp_ns
            if age > self.max_age_ns:
                return Rejected("stale", f"age {age / 1e6:.1f} ms")
            if age < -self.future_ns:
                return Rejected("future", f"stamp {-age / 1e6:.1f} ms ahead")
        if self.live(now_ns) and self.last_seq is not None:
            step = m.seq - self.last_seq
            if step <= 0:
                return Rejected("seq", f"seq {m.seq} after {self.last_seq}")
            if step > self.seq_window:
                return Rejected(
                    "seq_jump", f"seq {m.seq} is {step} ahead of {self.last_seq} (window "
                    f"{self.seq_window})"
                )
            self.lost += step - 1
        else:
            self.streams += 1
        self.last_seq = m.seq
        self.last_valid_ns = now_ns
        return m


def endpoint_error(endpoint: str, *, bind: bool) -> str | None:
    """What is wrong with a ZMQ endpoint's port, or None: ZMQ takes ``tcp://h:99999`` and
    uses some other port (99999 mod 65536) while every message says :99999. A port must be
    1..65535; binding may also use ``*`` or 0 (the system picks one, and the bridge says
    which)."""
    if not endpoint.startswith("tcp://"):
        return None
    rest = endpoint[len("tcp://"):]
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        return f"expected tcp://HOST:PORT, got {endpoint!r}"
    if bind and port in ("*", "0"):
        return None
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        return f"port {port!r} is not within 1..65535"
    return None
