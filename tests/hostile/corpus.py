"""The damaged-file corpus: run files broken in every way a disk, a copy or a hand can break
them, generated from two short real recordings (the loop with a Recorder).

``make_corpus`` writes one folder per case (the file in it, so that the folder commands,
summary and analyze, read it too) and says of each case what the readers must make of it:
``header_damaged`` cases must still export every intact block of the original.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import msgpack
import numpy as np

#: The two recordings: 12 s at 100 Hz in 0.5 s blocks (24 blocks; window ticks 500..1199,
#: the first reposition at 10 s).
DURATION_S = 12.0
BLOCK_S = 0.5


def record(path: Path, seed: int, duration_s: float = DURATION_S) -> Path:
    """A model-pilot run with remnant, recorded by the real loop."""
    from app.clock import SimClock
    from app.config import load_config
    from app.loop import run
    from pilot_models.model_pilot import ModelPilot
    from sessions.recorder import Recorder

    cfg = load_config().replace(**{"timing.block_s": BLOCK_S})
    run(cfg, SimClock(cfg.timing.rate_hz), ModelPilot(cfg), [Recorder(path)], seed=seed,
        duration_s=duration_s)
    return path


@dataclass
class Rec:
    start: int
    end: int
    kind: str
    rec: dict


def records(raw: bytes) -> list[Rec]:
    """Every record of a good file with its byte range."""
    up = msgpack.Unpacker(raw=False)
    up.feed(raw)
    out, pos = [], 0
    for r in up:
        out.append(Rec(pos, up.tell(), r["kind"], r))
        pos = up.tell()
    return out


@dataclass
class Case:
    name: str
    path: Path
    #: The header is damaged but every block intact: the export must hold the original.
    header_damaged: bool = False
    #: Nothing is wrong (the control case): every command exits 0 without a warning.
    intact: bool = False
    #: The damage cannot be seen in the file itself (a block of another run at the same
    #: ticks, written before blocks carried their run's header_crc32): only verify finds it.
    undetectable: bool = False


def _packb(rec: dict) -> bytes:
    from sessions.runfile import packb

    return packb(rec)


def pack_header(h: dict) -> bytes:
    """The header packed as lrsim packs it (with its crc32; before that existed, plainly:
    so that this corpus also runs against the code before the fix)."""
    try:
        from sessions.runfile import pack_header as pack
    except ImportError:
        from sessions.runfile import packb as pack
    return pack(h)


def _with_header(recs: list[Rec], raw: bytes, change) -> bytes:
    """The file with its header changed by ``change(header)`` and packed with its CRC."""

    h = dict(recs[0].rec)
    change(h)
    return pack_header(h) + raw[recs[0].end :]


def _nan_block(recs: list[Rec], raw: bytes, index: int) -> bytes:
    """Block ``index`` with every sample NaN, under a valid CRC (a writer that wrote NaN)."""
    from sessions.runfile import SAMPLE

    b = next(r for r in recs if r.kind == "block" and r.rec["index"] == index)
    rec = dict(b.rec)
    rec["data"] = {k: np.full(rec["n"], np.nan, dtype=SAMPLE).tobytes() for k in rec["data"]}
    crc = 0
    for v in rec["data"].values():
        crc = zlib.crc32(v, crc)
    rec["crc32"] = crc
    return raw[: b.start] + _packb(rec) + raw[b.end :]


def _flip(raw: bytes, at: int, mask: int = 0xFF) -> bytes:
    b = bytearray(raw)
    b[at] ^= mask
    return bytes(b)


def make_corpus(base: Path, other: Path, out: Path, full: bool = False) -> list[Case]:
    """Every case as a folder under ``out`` holding one file ``run.lrrun``. ``full``: many
    more truncation offsets and byte flips (LRSIM_CORPUS_FULL=1)."""
    raw = base.read_bytes()
    oth = other.read_bytes()
    recs = records(raw)
    orecs = records(oth)
    head = recs[0]
    blocks = [r for r in recs if r.kind == "block"]
    oblocks = [r for r in orecs if r.kind == "block"]
    footer = recs[-1]
    event = next(r for r in recs if r.kind == "event")
    assert head.kind == "header" and footer.kind == "footer" and len(blocks) == 24
    b5, b6 = blocks[5], blocks[6]  # ticks 250..299 (run-in) and 300..349
    cases: dict[str, tuple[bytes, dict]] = {}

    def add(name: str, data: bytes, **kw) -> None:
        cases[name] = (data, kw)

    add("intact", raw, intact=True)
    # truncations: inside the header, at record boundaries, inside blocks and the footer
    cuts = {1, 37, head.end - 1, head.end, head.end + 3, blocks[3].start + 700,
            blocks[9].end, footer.start + 5, len(raw) - 1}
    if full:
        cuts |= set(range(0, len(raw), 997)) | {r.end for r in recs} | {r.start + 1 for r in recs}
    for n in sorted(c for c in cuts if 0 < c < len(raw)):
        add(f"cut-{n}", raw[:n])
    # one byte flipped in the header: the offsets (a bad UTF-8 byte), and bits that
    # still decode (only the header's CRC tells)
    for at in (10, 200, 2000):
        add(f"header-flip-{at}", _flip(raw, at), header_damaged=True)
    for at in (1500, head.end - 3):
        add(f"header-bit-{at}", _flip(raw, at, 0x01), header_damaged=True)
    if full:
        for at in range(0, head.end, 53):
            add(f"header-bit-{at}", _flip(raw, at, 0x04))
    # the first block's header (its map, index, tick0, n), its payload, its CRC
    i_tick0 = raw.index(b"\xa5tick0", b6.start) + 6
    i_crc = raw.index(b"\xa5crc32", b6.start) + 6
    add("block-map-flip", _flip(raw, b6.start))
    add("block-tick0-flip", _flip(raw, i_tick0 + 1, 0x40))
    add("block-payload-flip", _flip(raw, b6.start + 400, 0x10))
    add("block-crc-flip", _flip(raw, i_crc + 2))
    add("footer-flip", _flip(raw, footer.start + 12))
    add("event-flip", _flip(raw, event.start + 3))
    if full:
        for at in range(head.end, len(raw), 331):
            add(f"flip-{at}", _flip(raw, at, 0x20))
    # splices from another run: whole blocks at their own ticks, blocks inserted, and a torn
    # piece of the other run's bytes in the middle of a block
    ob6 = next(r for r in oblocks if r.rec["index"] == 6)
    add("splice-other-block", raw[: b6.start] + oth[ob6.start : ob6.end] + raw[b6.end :])
    add("splice-other-blocks-inserted",
        raw[: blocks[8].end] + oth[oblocks[2].start : oblocks[4].end] + raw[blocks[8].end :])
    add("splice-other-bytes", raw[: b6.start + 300] + oth[5000:6000] + raw[b6.start + 300 :])
    # a block written before blocks carried header_crc32 (an old file's): undetectable
    old6 = dict(ob6.rec)
    old6.pop("header_crc32", None)
    add("splice-other-block-no-run-crc", raw[: b6.start] + _packb(old6) + raw[b6.end :],
        undetectable=True)
    # a missing block (run-in, window), a duplicated one, NaN blocks under a valid CRC
    add("missing-block-run-in", raw[: b5.start] + raw[b5.end :])
    add("missing-block-window", raw[: blocks[15].start] + raw[blocks[15].end :])
    add("duplicated-block", raw[: b6.end] + raw[b6.start : b6.end] + raw[b6.end :])
    add("nan-block-run-in", _nan_block(recs, raw, 5))
    add("nan-block-window", _nan_block(recs, raw, 15))
    most = raw
    for i in (12, 15, 18, 21):  # no stretch of the window is half of it
        most = _nan_block(records(most), most, i)
    add("nan-blocks-most-of-window", most)
    # headers that say something impossible (all under a valid CRC)
    add("header-channel-not-in-blocks",
        _with_header(recs, raw, lambda h: h.update(channels={**h["channels"], "zz": "m"})))
    add("header-200k-channels", _with_header(
        recs, raw, lambda h: h.update(channels={f"c{i}": "m" for i in range(200_000)})),
        header_damaged=True)
    add("header-measurement-start-1e15", _with_header(
        recs, raw, lambda h: h["run"].update(measurement_start_tick=10**15)))
    add("header-seed-2**64", _with_header(
        recs, raw, lambda h: h["run"].update(seed=str(2**64))))
    add("header-seed-negative", _with_header(recs, raw, lambda h: h["run"].update(seed=-1)))
    add("header-rate-zero", _with_header(recs, raw, lambda h: h.update(rate_hz=0.0)),
        header_damaged=True)
    add("header-config-list", _with_header(recs, raw, lambda h: h.update(config=[1, 2])))
    # not run files at all
    rng = np.random.default_rng(0)
    add("garbage", rng.integers(0, 256, 20_000, dtype=np.uint8).tobytes())
    add("garbage-then-blocks", rng.integers(0, 256, 3000, dtype=np.uint8).tobytes()
        + raw[head.end :], header_damaged=True)
    add("empty", b"")
    add("zeros", bytes(1 << 20))
    out.mkdir(parents=True, exist_ok=True)
    made = []
    for name, (data, kw) in cases.items():
        d = out / name
        d.mkdir()
        p = d / "run.lrrun"
        p.write_bytes(data)
        made.append(Case(name, p, **kw))
    return made
