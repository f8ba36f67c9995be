"""The motion message's decoder and stream validator: hypothesis fuzzing (never raises, never
accepts junk) and the seq / stale-gap / age rules."""

from __future__ import annotations

import math

import msgpack
from hypothesis import given, settings
from hypothesis import strategies as st

from io_devices.motion_protocol import (
    KEYS,
    Envelope,
    Message,
    Rejected,
    StreamValidator,
    decode,
    encode,
)

ENV = Envelope()


def valid(seq: int = 0, stamp: int = 1_000_000_000, **over) -> dict:
    d = {
        "v": 1,
        "seq": seq,
        "t": seq * 0.01,
        "stamp_ns": stamp,
        "roll": 0.1,
        "lateral": -3.66,
        "roll_rate": 0.2,
        "lateral_vel": 0.0,
        "lateral_acc": 0.5,
        "mode": "run",
    }
    d.update(over)
    return d


def oracle(d: object) -> bool:
    """An independent statement of what a valid v1 message is."""
    if not isinstance(d, dict) or set(d) != set(KEYS):
        return False

    def num(x):
        return type(x) in (int, float) and math.isfinite(x)

    def uint(x):
        return type(x) is int and 0 <= x < 2**64

    bounds = {"roll": 1.0, "lateral": 10.0, "roll_rate": 10.0, "lateral_vel": 20.0,
              "lateral_acc": 50.0}
    return (
        type(d["v"]) is int and d["v"] == 1
        and uint(d["seq"]) and uint(d["stamp_ns"])
        and num(d["t"]) and 0 <= d["t"] <= 1e7
        and d["mode"] in ("run", "hold", "end") and type(d["mode"]) is str
        and all(num(d[k]) and abs(d[k]) < 2**53 and abs(d[k]) <= b for k, b in bounds.items())
    )


scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.binary(max_size=8),
    st.sampled_from(["run", "hold", "end"]),
)


@st.composite
def mutated(draw) -> dict:
    """A valid message with some values replaced, keys dropped or added."""
    d = valid(draw(st.integers(0, 10**6)), t=draw(st.floats(0.0, 1e4)))
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=3, unique=True)):
        d[key] = draw(scalars)
    if draw(st.booleans()):
        d.pop(draw(st.sampled_from(KEYS)))
    if draw(st.integers(0, 9)) == 0:
        d[draw(st.text(min_size=1, max_size=6))] = draw(scalars)
    return d


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=600))
def test_random_bytes_never_raise_and_only_valid_maps_pass(data: bytes) -> None:
    out = decode(data, ENV)
    assert isinstance(out, (Message, Rejected))
    if isinstance(out, Message):
        assert oracle(msgpack.unpackb(data, raw=False))


@settings(max_examples=600, deadline=None)
@given(mutated())
def test_decode_accepts_exactly_the_valid_messages(d: dict) -> None:
    try:
        data = msgpack.packb(d, use_bin_type=True)
    except (OverflowError, ValueError, TypeError):
        return
    out = decode(data, ENV)
    assert isinstance(out, Message) == oracle(d), (d, out)
    if isinstance(out, Message):
        assert out.roll == d["roll"] and out.seq == d["seq"] and out.mode == d["mode"]


@settings(max_examples=200, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-10.0, 10.0), st.integers(0, 2**63))
def test_valid_messages_round_trip(roll: float, lateral: float, seq: int) -> None:
    m = decode(encode(valid(seq, t=12.5, roll=roll, lateral=lateral)), ENV)
    assert isinstance(m, Message) and (m.roll, m.lateral, m.seq) == (roll, lateral, seq)


def test_specific_junk_is_rejected_with_its_reason() -> None:
    cases = {
        b"\xc1": "msgpack",
        msgpack.packb([1, 2, 3]): "msgpack",  # arrays are refused by the unpacker
        msgpack.packb(5): "type",
        encode(valid(roll=float("nan"))): "not_finite",
        encode(valid(lateral=float("inf"))): "not_finite",
        encode(valid(roll="0.1")): "type",
        encode(valid(seq=1.0)): "type",
        encode(valid(seq=True)): "type",
        encode(valid(v=2)): "version",
        encode(valid(v=1.0)): "version",
        encode(valid(mode="fly")): "mode",
        encode(valid(roll=3.0)): "envelope",
        encode(valid(t=-1.0)): "range",
        encode(valid(t=2.0**53)): "range",
        encode({k: v for k, v in valid().items() if k != "roll"}): "keys",
        encode({**valid(), "extra": 1}): "keys",
        encode(valid()) + b"\x00": "msgpack",  # trailing bytes
        b"\x00" * 600: "size",
    }
    for data, reason in cases.items():
        out = decode(data, ENV)
        assert isinstance(out, Rejected) and out.reason == reason, (data[:20], out)


def test_seq_must_rise_within_a_live_stream_and_a_restart_is_accepted_after_the_gap() -> None:
    ms = 1_000_000
    v = StreamValidator(ENV, stale_ns=100 * ms, max_age_ns=50 * ms)
    now = 10_000 * ms

    def send(seq: int, at: int):
        return v.check(encode(valid(seq, stamp=at)), at)

    assert isinstance(send(5, now), Message)
    assert isinstance(send(9, now + 10 * ms), Message)
    assert v.lost == 3  # 6, 7, 8 never arrived
    old = send(9, now + 20 * ms)
    assert isinstance(old, Rejected) and old.reason == "seq"
    assert isinstance(send(3, now + 30 * ms), Rejected)  # a replayed old message
    # rejected messages do not keep the stream alive: 100 ms after the last valid one a
    # restarted simulator (seq from 0) is a new stream
    assert isinstance(send(0, now + 80 * ms), Rejected)
    assert isinstance(send(0, now + 111 * ms), Message)
    assert v.streams == 2 and v.rejected == 3 and v.reasons == {"seq": 3}


def test_age_limits_from_stamp_ns() -> None:
    ms = 1_000_000
    v = StreamValidator(ENV, max_age_ns=50 * ms)
    now = 10_000 * ms
    assert v.check(encode(valid(1, stamp=now - 60 * ms)), now).reason == "stale"
    assert v.check(encode(valid(2, stamp=now + 10 * ms)), now).reason == "future"
    assert isinstance(v.check(encode(valid(3, stamp=now - 40 * ms)), now), Message)
    off = StreamValidator(ENV, max_age_ns=0)  # a simulator on another host: no age check
    assert isinstance(off.check(encode(valid(1, stamp=0)), now), Message)


def test_one_forged_huge_seq_does_not_lock_a_live_stream_out() -> None:
    """A valid-looking seq of 2^64 - 1 inside a live stream is refused (an absurd jump), does
    not move the stored seq, and the stream's next message is accepted as usual."""
    ms = 1_000_000
    v = StreamValidator(ENV, stale_ns=100 * ms, max_age_ns=50 * ms)
    now = 10_000 * ms
    for i in range(5):
        assert isinstance(v.check(encode(valid(i, stamp=now + i * 10 * ms)), now + i * 10 * ms),
                          Message)
    at = now + 45 * ms
    forged = v.check(encode(valid(2**64 - 1, stamp=at, t=0.5)), at)  # t in range
    assert isinstance(forged, Rejected) and forged.reason == "seq_jump"
    assert v.last_seq == 4
    for i in range(5, 40):  # 350 ms more of the live stream: none refused, no stale gap
        at = now + i * 10 * ms
        assert isinstance(v.check(encode(valid(i, stamp=at)), at), Message), i
    assert v.streams == 1 and v.lost == 0 and v.reasons == {"seq_jump": 1}


def test_a_jump_within_the_window_is_a_gap_and_one_beyond_it_is_refused() -> None:
    ms = 1_000_000
    v = StreamValidator(ENV, stale_ns=100 * ms, max_age_ns=0, seq_window=100)
    now = 10_000 * ms
    assert isinstance(v.check(encode(valid(1000)), now), Message)
    assert v.check(encode(valid(1101)), now + ms).reason == "seq_jump"  # 101 ahead
    assert isinstance(v.check(encode(valid(1100)), now + 2 * ms), Message)  # 100 ahead: a gap
    assert v.lost == 99
    # after the stale gap any seq starts a new stream, however far from the old one
    assert isinstance(v.check(encode(valid(2**64 - 1, t=0.5)), now + 103 * ms), Message)
    assert isinstance(v.check(encode(valid(0)), now + 204 * ms), Message)  # a restart
    assert v.streams == 3


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.integers(1, 50), min_size=1, max_size=60),
    st.lists(st.tuples(st.integers(0, 59), st.one_of(
        st.integers(51, 2**64 - 1),  # ahead of the stream beyond the window
        st.integers(-(2**20), 0),  # the stream's current seq or older
    )), max_size=20),
    st.integers(0, 2**40),
)
def test_forged_seqs_never_disturb_a_live_stream(gaps: list[int], forged: list, start: int) -> None:
    """A live stream with gaps within the window, with forged messages (absurd jumps ahead,
    replays of old seqs) interleaved anywhere: every stream message is accepted, every forged
    one refused, and the lost count is the stream's own gaps."""
    ms = 1_000_000
    window = 50
    v = StreamValidator(ENV, stale_ns=100 * ms, max_age_ns=0, seq_window=window)
    at = 10_000 * ms
    seq = start
    assert isinstance(v.check(encode(valid(seq, t=0.5)), at), Message)
    inject: dict[int, list[int]] = {}
    for i, off in forged:
        inject.setdefault(i, []).append(off)
    for i, gap in enumerate(gaps):
        for off in inject.get(i, []):
            bad = seq + off if off <= 0 else seq + window + (off - 50)
            if not 0 <= bad < 2**64:
                continue
            at += ms
            assert isinstance(v.check(encode(valid(bad, t=0.5)), at), Rejected), (seq, bad)
            assert v.last_seq == seq
        seq += gap
        at += 10 * ms
        assert isinstance(v.check(encode(valid(seq, t=0.5)), at), Message), (seq, gap)
    assert v.streams == 1 and v.lost == sum(gaps) - len(gaps)
