"""Fuzz the reader: truncated, bit-flipped and random files never crash it. The only error
it may raise is RunFileError (no readable header), and what it returns is self-consistent."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.clock import SimClock
from app.loop import run
from pilot_models.model_pilot import ModelPilot
from sessions.recorder import Recorder
from sessions.runfile import RunFileError, read_run


@pytest.fixture(scope="module")
def small(tmp_path_factory, cfg) -> bytes:
    path = tmp_path_factory.mktemp("fuzz") / "s.lrrun"
    c = cfg.replace(**{"timing.block_s": 0.1})
    run(c, SimClock(), ModelPilot(c), [Recorder(path)], duration_s=0.6)
    return path.read_bytes()


def _read(tmp_path_factory, data: bytes):
    path = tmp_path_factory.getbasetemp() / "fuzzed.lrrun"
    path.write_bytes(data)
    try:
        d = read_run(path)
    except RunFileError:
        return None
    n = d.n_ticks
    assert all(isinstance(a, np.ndarray) and a.shape == (n,) for a in d.channels.values())
    assert isinstance(d.notes, list) and all(isinstance(s, str) for s in d.notes)
    if not d.complete:
        assert d.notes or (d.footer is not None and d.footer.get("complete") is not True)
    d.metrics()
    return d


SETTINGS = settings(max_examples=400, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


@SETTINGS
@given(st.data())
def test_truncated_and_bit_flipped(small, tmp_path_factory, data):
    raw = bytearray(small)
    cut = data.draw(st.integers(0, len(raw)))
    flips = data.draw(st.lists(st.tuples(st.integers(0, len(raw) - 1), st.integers(0, 7)),
                               max_size=6))
    for i, bit in flips:
        raw[i] ^= 1 << bit
    d = _read(tmp_path_factory, bytes(raw[:cut]))
    if d is not None and not flips:
        assert d.n_ticks <= 60 and not d.damaged


@SETTINGS
@given(st.binary(max_size=3000))
def test_random_bytes(tmp_path_factory, blob):
    _read(tmp_path_factory, blob)


@SETTINGS
@given(st.data())
def test_random_bytes_after_a_good_header(small, tmp_path_factory, data):
    import msgpack

    up = msgpack.Unpacker(raw=False)
    up.feed(small)
    up.unpack()
    head = small[: up.tell()]
    tail = data.draw(st.binary(max_size=2000))
    # sometimes splice in pieces of real records so the resync path is exercised
    if data.draw(st.booleans()):
        a = data.draw(st.integers(len(head), len(small)))
        tail = tail[: len(tail) // 2] + small[a : a + 600] + tail[len(tail) // 2 :]
    d = _read(tmp_path_factory, head + tail)
    assert d is not None and not d.complete
