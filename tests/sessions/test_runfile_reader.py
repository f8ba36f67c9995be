"""The run file on disk: the bytes decode with plain msgpack to what the loop produced, and
the reader keeps every whole block of a file torn at any byte."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from app.clock import SimClock
from app.config import to_dict
from app.loop import SinkBase, run
from pilot_models.model_pilot import ModelPilot
from plant import channels as ch
from sessions.recorder import Recorder
from sessions.runfile import RunFileError, read_run


class Capture(SinkBase):
    def __init__(self):
        self.frames = []
        self.events = []

    def on_event(self, k, name, data):
        self.events.append((k, name))

    def on_frame(self, k, frame):
        self.frames.append(frame.copy())


def test_bytes_on_disk_are_the_loop_frames(tmp_path, cfg):
    path = tmp_path / "r.lrrun"
    cap = Capture()
    out = run(cfg, SimClock(), ModelPilot(cfg), [cap, Recorder(path)], seed=5, duration_s=7.3)
    frames = np.array(cap.frames)
    with open(path, "rb") as f:
        recs = list(msgpack.Unpacker(f, raw=False))
    head, foot = recs[0], recs[-1]
    assert head["kind"] == "header" and head["format"] == "lrsim-run" and head["version"] == 1
    assert head["rate_hz"] == 100.0
    assert list(head["channels"]) == list(ch.BASE_CHANNELS) + ["remnant"]
    assert head["channels"]["phi"] == "rad" and head["channels"]["y"] == "m"
    assert head["config"] == msgpack.unpackb(msgpack.packb(to_dict(cfg)), raw=False)
    assert head["run"]["input"] == "model" and head["run"]["seed"] == 5
    assert head["run"]["pilot"] == "RLFF" and head["run"]["remnant"] is True
    assert head["software"]["numpy"] == np.__version__ and "pygame" in head["software"]
    assert head["created"].endswith("Z")
    blocks = [r for r in recs if r["kind"] == "block"]
    assert [b["index"] for b in blocks] == list(range(len(blocks)))
    k = 0
    for b in blocks:
        assert b["tick0"] == k and 0 < b["n"] <= 100  # at most a second of run per block
        k += b["n"]
    assert k == 730 == len(frames)
    for name in head["channels"]:
        col = np.concatenate([np.frombuffer(b["data"][name], "<f8") for b in blocks])
        assert col.tobytes() == np.ascontiguousarray(frames[:, ch.INDEX[name]]).tobytes()
    names = [(r["tick"], r["name"]) for r in recs if r["kind"] == "event"]
    assert names == cap.events and (500, "measurement_start") in names
    assert foot == {**foot, "kind": "footer", "ticks": 730, "complete": True,
                    "reason": "completed"}
    assert foot["metrics"]["rms_ey_m"] == out.metrics["rms_ey_m"]
    # and the reader agrees with the raw decoding
    data = read_run(path)
    assert data.complete and data.notes == [] and data.n_ticks == 730 and data.rate_hz == 100.0
    assert data.config == cfg.replace(**{})
    for name in head["channels"]:
        assert np.array_equal(data.channels[name], frames[:, ch.INDEX[name]])
    assert data.metrics()["max_ey_m"] == out.metrics["max_ey_m"]


def test_torn_at_every_byte(tmp_path, cfg):
    """Cut a small file at every byte: every whole block before the cut is kept, the result
    is incomplete with a note, and nothing crashes."""
    path = tmp_path / "small.lrrun"
    c = cfg.replace(**{"timing.block_s": 0.05})
    run(c, SimClock(), ModelPilot(c), [Recorder(path)], duration_s=0.2)
    raw = path.read_bytes()
    full = read_run(path)
    assert full.complete and full.n_ticks == 20
    # byte offsets where each record ends
    up = msgpack.Unpacker(raw=False)
    up.feed(raw)
    ends, kinds = [], []
    for rec in up:
        ends.append(up.tell())
        kinds.append(rec["kind"])
    assert kinds[0] == "header" and kinds[-1] == "footer" and kinds.count("block") == 4
    cut = tmp_path / "cut.lrrun"
    for n in range(len(raw)):
        cut.write_bytes(raw[:n])
        if n < ends[0]:
            with pytest.raises(RunFileError):
                read_run(cut)
            continue
        d = read_run(cut)
        whole = [i for i, e in enumerate(ends) if e <= n]
        expect = 5 * sum(1 for i in whole if kinds[i] == "block")
        assert d.n_ticks == expect, n
        assert not d.complete and d.footer is None and not d.damaged
        assert any("no footer" in s for s in d.notes)
        if n not in ends:
            assert any(f"file ends mid-record at byte {n}" in s for s in d.notes), d.notes
        for name, arr in d.channels.items():
            assert np.array_equal(arr, full.channels[name][:expect])


def test_damage_in_the_middle_is_reported_with_its_offset(tmp_path, cfg):
    path = tmp_path / "r.lrrun"
    run(cfg, SimClock(), ModelPilot(cfg), [Recorder(path)], duration_s=3.0)
    raw = bytearray(path.read_bytes())
    up = msgpack.Unpacker(raw=False)
    up.feed(bytes(raw))
    starts, pos = [], 0
    for rec in up:
        starts.append((pos, rec["kind"], rec.get("tick0")))
        pos = up.tell()
    # break the structure of the third block: its map marker becomes an invalid byte
    off, _, k0 = [s for s in starts if s[1] == "block"][2]
    raw[off] = 0xC1  # never used by msgpack
    bad = tmp_path / "bad.lrrun"
    bad.write_bytes(bytes(raw))
    d = read_run(bad)
    assert d.damaged and not d.complete and d.footer is not None
    assert any(s.startswith(f"byte {off}:") for s in d.notes), d.notes
    assert d.n_ticks == 300 and np.isnan(d.channels["y"][k0 : k0 + 50]).all()
    good = read_run(path)
    assert np.array_equal(d.channels["y"][k0 + 50 :], good.channels["y"][k0 + 50 :])
    # flip one byte of a sample: the block's checksum names it
    raw = bytearray(path.read_bytes())
    i = raw.find(good.channels["phi"][150].tobytes())
    raw[i + 3] ^= 0x10
    bad.write_bytes(bytes(raw))
    d = read_run(bad)
    assert d.damaged and not d.complete and (150, 200) in d.bad_ticks
    assert any("fails its checksum" in s and "ticks 150..199" in s for s in d.notes), d.notes


def test_not_a_run_file(tmp_path):
    p = tmp_path / "x.lrrun"
    with pytest.raises(RunFileError, match="no such run file"):
        read_run(p)
    p.write_bytes(b"")
    with pytest.raises(RunFileError, match="empty"):
        read_run(p)
    p.write_bytes(msgpack.packb({"kind": "header", "format": "other"}))
    with pytest.raises(RunFileError, match="not an lrsim run file"):
        read_run(p)


def test_a_corrupt_tick0_is_a_bad_block_not_a_huge_allocation(tmp_path, cfg):
    """tick0 is outside the block's checksum: a flipped high bit must not make the reader
    NaN-fill 2**40 ticks (MemoryError) — the block is skipped, the rest is kept."""
    from sessions.runfile import packb

    path = tmp_path / "r.lrrun"
    run(cfg, SimClock(), ModelPilot(cfg), [Recorder(path)], duration_s=3.0)
    with open(path, "rb") as f:
        recs = list(msgpack.Unpacker(f, raw=False))
    blocks = [r for r in recs if r["kind"] == "block"]
    victim = blocks[2]
    k0, n = victim["tick0"], victim["n"]
    victim["tick0"] = k0 + (1 << 40)
    bad = tmp_path / "bad.lrrun"
    bad.write_bytes(b"".join(packb(r) for r in recs))
    d = read_run(bad)
    assert d.damaged and not d.complete and d.n_ticks == 300
    assert any("beyond the run's 300" in s for s in d.notes), d.notes
    assert np.isnan(d.channels["y"][k0 : k0 + n]).all()
    good = read_run(path)
    assert np.array_equal(d.channels["y"][k0 + n :], good.channels["y"][k0 + n :])
