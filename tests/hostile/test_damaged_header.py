"""Issue 13, finding 5: one damaged byte in the header lost the whole run
(``not an lrsim run file (UnicodeDecodeError)``) although every block was intact, and a
header listing a channel that the blocks lack skipped every block (0 ticks, exit 0).

The blocks carry their own channel names and CRCs: the reader recovers what they hold and
says what was lost. New headers carry a crc32 (docs/FORMAT.md) so that a flipped bit that
still decodes is told too; old files, without it, still read."""

from __future__ import annotations

import zlib
from pathlib import Path

import msgpack
import numpy as np
import pytest

from sessions.runfile import read_run
from tests.hostile.corpus import _flip, pack_header, records
from tests.hostile.helpers import lrsim, one_line_error

OLD = Path(__file__).resolve().parents[1] / "fixtures" / "v1_732bcd9_rlff_seed3.lrrun"


def _same_samples(d, good) -> None:
    assert list(d.channels) == list(good.channels)
    for name, arr in good.channels.items():
        assert d.channels[name].tobytes() == arr.tobytes(), name


def test_the_header_crc_is_on_disk_as_documented(run12):
    """FORMAT.md: the header's last key is crc32, the CRC-32 of the record's bytes before
    that key; any msgpack reader sees it as one more key."""
    raw = run12.read_bytes()
    head = records(raw)[0]
    rec = raw[head.start : head.end]
    i = rec.rfind(b"\xa5crc32")
    assert i > 0 and list(head.rec)[-1] == "crc32"
    assert head.rec["crc32"] == zlib.crc32(rec[:i])
    assert rec[i + 6 :] == msgpack.packb(head.rec["crc32"])
    blocks = [r.rec for r in records(raw) if r.kind == "block"]
    assert all(b["header_crc32"] == head.rec["crc32"] for b in blocks)


@pytest.mark.parametrize("at,mask", [(10, 0xFF), (200, 0xFF), (2000, 0xFF),
                                     (1500, 0x01), (-3, 0x01), (0, 0xFF), (5, 0x20)])
def test_a_flipped_header_byte_keeps_every_block(run12, tmp_path, at, mask):
    raw = run12.read_bytes()
    head = records(raw)[0]
    bad = tmp_path / "bad.lrrun"
    bad.write_bytes(_flip(raw, at % head.end, mask))
    d = read_run(bad)
    good = read_run(run12)
    assert d.header_damaged and d.damaged and not d.complete
    assert d.n_ticks == 1200 and d.rate_hz == 100.0 and d.measurement_start_tick == 500
    _same_samples(d, good)
    assert "header (bytes 0.." in d.notes[0] and "configuration and description are lost" \
        in d.notes[0] and "1200 ticks of 16 channels recovered" in d.notes[0], d.notes
    assert d.footer == good.footer and len(d.events) == len(good.events)


def test_an_old_file_without_header_crc_reads_and_recovers(tmp_path):
    """The compatibility rule: the fixture of 732bcd9 (no header crc32) reads as before,
    and with a damaged header byte its blocks are still recovered."""
    good = read_run(OLD)
    assert "crc32" not in good.header and good.complete and good.notes == []
    bad = tmp_path / "old.lrrun"
    bad.write_bytes(_flip(OLD.read_bytes(), 200))
    d = read_run(bad)
    assert d.header_damaged and d.n_ticks == good.n_ticks == 700
    _same_samples(d, good)


def test_a_header_damaged_file_exports_and_refuses_to_verify(run12, tmp_path):
    raw = run12.read_bytes()
    bad = tmp_path / "bad.lrrun"
    bad.write_bytes(_flip(raw, 200))
    res = lrsim("export", bad, "--to", "npz", "--out", tmp_path / "x.npz")
    assert res.returncode == 0 and "1200 ticks, 16 channels" in res.stdout, res.stderr
    assert "the header (bytes 0.." in res.stderr
    good = read_run(run12)
    with np.load(tmp_path / "x.npz") as z:
        for name, arr in good.channels.items():
            assert z[name].tobytes() == arr.tobytes()
    msg = one_line_error(lrsim("replay", bad, "--verify"), "replay")
    assert "the header is damaged" in msg and "configuration is lost" in msg


def test_a_header_channel_the_blocks_lack_is_left_out_not_every_block(run12, tmp_path):
    raw = run12.read_bytes()
    recs = records(raw)
    h = dict(recs[0].rec)
    h["channels"] = {**h["channels"], "zz": "m"}
    bad = tmp_path / "extra.lrrun"
    bad.write_bytes(pack_header(h) + raw[recs[0].end :])
    d = read_run(bad)
    assert d.n_ticks == 1200 and "zz" not in d.channels and not d.header_damaged
    assert any("zz that no block holds: left out" in s for s in d.notes), d.notes
    res = lrsim("export", bad, "--to", "csv", "--out", tmp_path / "x.csv")
    assert res.returncode == 0 and "1200 ticks" in res.stdout
    assert "zz that no block holds" in res.stderr


def test_a_block_of_another_run_is_told_and_ignored(run12, other12, tmp_path):
    raw, oth = run12.read_bytes(), other12.read_bytes()
    b6 = [r for r in records(raw) if r.kind == "block"][6]
    o6 = [r for r in records(oth) if r.kind == "block"][6]
    bad = tmp_path / "splice.lrrun"
    bad.write_bytes(raw[: b6.start] + oth[o6.start : o6.end] + raw[b6.end :])
    d = read_run(bad)
    assert any("block 6 (ticks 300..349) belongs to another run" in s for s in d.notes)
    assert np.isnan(d.channels["y"][300:350]).all() and d.damaged
    good = read_run(run12)
    assert d.channels["y"][350:].tobytes() == good.channels["y"][350:].tobytes()


def test_nothing_recoverable_is_one_line(tmp_path):
    p = tmp_path / "g.lrrun"
    p.write_bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    msg = one_line_error(lrsim("export", p, "--to", "csv", "--out", tmp_path / "x"), "export")
    assert msg.startswith(f"{p}: not an lrsim run file")
