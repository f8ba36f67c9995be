"""Run file format v1 (``.lrrun``): a plain sequence of msgpack maps, documented in
docs/FORMAT.md so that it can be read without lrsim.

    header, then blocks (each channel: n little-endian float64 covering consecutive ticks)
    and events in the order they happened, then the footer (missing if the run was killed).

The reader never trusts the file: a run killed mid-write keeps every whole block, damage in
the middle is reported with its byte offset and skipped, and nothing the bytes say can make
it crash (the hypothesis fuzz test holds it to that).
"""

from __future__ import annotations

import importlib.metadata
import math
import platform
import re
import subprocess
import zlib
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from plant.errors import UsageError

FORMAT = "lrsim-run"
VERSION = 1
EXTENSION = ".lrrun"
SAMPLE = np.dtype("<f8")

#: What a record starts with when it was written by lrsim: a small map whose first key is
#: "kind" (fixmap marker, then the fixstr "kind"). The reader resynchronises on it.
_KIND_KEY = b"\xa4kind"
#: The header's last key (fixstr "crc32"), its CRC-32 after it (docs/FORMAT.md).
_CRC_KEY = b"\xa5crc32"

#: What a file may make the reader do (a file is never trusted). A day at 1 kHz of the
#: plant's 16 channels is 1.1 GB; a header is a few kB; the loop has 16 channels.
MAX_FILE_BYTES = 2 << 30
MAX_HEADER_BYTES = 1 << 20
MAX_CHANNELS = 256
MAX_HEADER_MAP = 4096  # entries of any map or list in a header (the config's are < 100)
MAX_RATE_HZ = 100_000.0
#: Seeds a run can have: what numpy's generators take and msgpack stores as an integer.
SEED_MAX = 2**64 - 1


class RunFileError(UsageError):
    """The file is not a readable lrsim run file at all (missing, or no valid header)."""


# --------------------------------------------------------------------------- writing


def utc_now() -> str:
    """ISO 8601 UTC with milliseconds, e.g. 2026-12-13T21:03:15.123Z."""
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


_SOFTWARE: dict | None = None


def software_versions() -> dict:
    """Versions of what made the numbers (pygame via metadata: a headless run never imports
    it). Computed once per process; the git call costs a few ms."""
    global _SOFTWARE
    if _SOFTWARE is None:
        sw: dict[str, Any] = {
            "lrsim": _version("lrsim"),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": _version("numba"),
            "pygame": _version("pygame-ce") or _version("pygame"),
            "msgpack": _version("msgpack"),
        }
        root = Path(__file__).resolve().parent.parent
        try:
            out = subprocess.run(
                ["git", "-C", str(root), "rev-parse", "HEAD"],
                capture_output=True, text=True, timeout=5, check=False,
            )
            if out.returncode == 0 and re.fullmatch(r"[0-9a-f]{40}", out.stdout.strip()):
                sw["git_commit"] = out.stdout.strip()
                dirty = subprocess.run(
                    ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                    capture_output=True, text=True, timeout=5, check=False,
                )
                if dirty.returncode == 0:
                    sw["git_dirty"] = bool(dirty.stdout.strip())
        except (OSError, subprocess.SubprocessError):
            pass
        _SOFTWARE = sw
    return dict(_SOFTWARE)


def _plain(obj: Any) -> Any:
    """msgpack ``default``: numpy scalars and arrays, tuples, anything else as text."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)


def packb(record: dict) -> bytes:
    """One record as msgpack bytes ("kind" must be the first key: the reader resyncs on it)."""
    return msgpack.packb(record, use_bin_type=True, default=_plain)


def pack_header(header: dict) -> bytes:
    """The header record with ``crc32`` as its last key: the CRC-32 of the record's bytes
    before that key (docs/FORMAT.md), so that a damaged header is told from a good one and
    its blocks are read without it."""
    body = {k: v for k, v in header.items() if k != "crc32"}
    raw = packb({**body, "crc32": 0})
    tail = _CRC_KEY + b"\x00"
    assert raw.endswith(tail)
    head = raw[: -len(tail)]
    return head + _CRC_KEY + msgpack.packb(zlib.crc32(head))


def header_crc_of(raw: bytes) -> int:
    """The crc32 of a header packed by ``pack_header`` (each block carries it as
    ``header_crc32``: a block spliced in from another run is told apart)."""
    return int(msgpack.unpackb(raw[raw.rfind(_CRC_KEY) + len(_CRC_KEY) :]))


def make_header(info: Any, created: str | None = None) -> dict:
    """The header record of a run described by the loop's RunInfo."""
    from plant.channels import UNITS
    from sessions.config import to_dict

    run = {
        **{k: v for k, v in info.source.items()},
        "seed": int(info.seed),
        "duration_s": info.timeline.duration_s,
        "n_ticks": info.timeline.n_ticks,
        "measurement_start_tick": info.timeline.measurement_start_tick,
        **info.meta,
    }
    return {
        "kind": "header",
        "format": FORMAT,
        "version": VERSION,
        "rate_hz": float(info.timeline.rate_hz),
        "channels": {name: UNITS.get(name, "") for name in info.channels},
        "config": to_dict(info.config),
        "run": run,
        "software": software_versions(),
        "created": utc_now(),
    }


def block_record(index: int, tick0: int, columns: dict[str, np.ndarray],
                 header_crc: int | None = None) -> dict:
    """A block record: every channel as n little-endian float64, plus a CRC-32 of the
    channels' bytes concatenated in order (so an altered sample is found, not just a torn
    record), and the run's header crc32 (so a block of another run is found)."""
    data = {name: (col if col.dtype == SAMPLE and col.flags.c_contiguous
                   else np.ascontiguousarray(col, dtype=SAMPLE)).tobytes()
            for name, col in columns.items()}
    n = len(next(iter(columns.values()))) if columns else 0
    crc = 0
    for b in data.values():
        crc = zlib.crc32(b, crc)
    rec = {"kind": "block", "index": index, "tick0": tick0, "n": n, "data": data, "crc32": crc}
    if header_crc is not None:
        rec["header_crc32"] = header_crc
    return rec


# --------------------------------------------------------------------------- reading


def upgrade_config(tree: dict, cfg):
    """The Config of a header written by an older lrsim, meaning what it meant then.

    ``remnant.intensity`` (SPEC §7): before it existed, the remnant's white noise was drawn
    with unit variance per tick. Variance per tick is now intensity / dt, so a header
    without the key gets intensity = 1 / rate_hz (= dt, the same float), for which the
    per-tick std is exactly 1.0: old runs re-simulate bit for bit."""
    rem = tree.get("remnant")
    if not (isinstance(rem, dict) and "intensity" in rem):
        cfg = cfg.replace(**{"remnant.intensity": 1.0 / cfg.timing.rate_hz})
    return cfg


@dataclass
class RunData:
    """A run file as read: its records, the channels as arrays, and what was wrong with it.

    ``complete`` is true only for a run that ended normally and whose file is whole.
    """

    path: str
    header: dict
    channels: dict[str, np.ndarray]
    events: list[dict]
    footer: dict | None
    complete: bool
    notes: list[str]
    damaged: bool = False  # something other than a torn end: skipped bytes, checksum failure
    blocks: int = 0
    bad_ticks: list[tuple[int, int]] = field(default_factory=list)  # [k0, k1) not trusted
    #: Why the file's own header could not be used (its config and run are then lost and
    #: ``header`` is rebuilt from the blocks), or None.
    header_damaged: str | None = None

    @property
    def rate_hz(self) -> float:
        return float(self.header["rate_hz"])

    @property
    def n_ticks(self) -> int:
        """Ticks on disk (whole blocks only)."""
        return len(next(iter(self.channels.values()))) if self.channels else 0

    @property
    def units(self) -> dict[str, str]:
        return dict(self.header.get("channels", {}))

    @property
    def run(self) -> dict:
        r = self.header.get("run")
        return r if isinstance(r, dict) else {}

    @property
    def torn(self) -> bool:
        return self.footer is None

    @property
    def config(self):
        """The run's resolved Config, rebuilt (and validated) from the header."""
        from sessions.config import ConfigError, from_dict

        if self.header_damaged:
            raise RunFileError(f"{self.path}: the header is damaged ({self.header_damaged}): "
                               "the run's configuration is lost")
        tree = self.header.get("config")
        if not isinstance(tree, dict):
            raise RunFileError(f"{self.path}: the header has no config")
        try:
            return upgrade_config(tree, from_dict(tree, f"{self.path} (header config)"))
        except ConfigError as exc:
            raise RunFileError(str(exc)) from None

    @property
    def measurement_start_tick(self) -> int:
        from plant.measures import measurement_start_tick

        k = self.run.get("measurement_start_tick")
        if isinstance(k, int) and not isinstance(k, bool) and k >= 0:
            return k
        try:
            start = float(self.header["config"]["timing"]["measurement_start_s"])
            return measurement_start_tick(start, self.rate_hz, 2**62)
        except (KeyError, TypeError, ValueError):
            return 0

    def metrics(self) -> dict[str, float]:
        """RMS(e_y) and max|e_y| over the measurement window, from the samples on disk
        (a torn run's are over what was kept)."""
        e = self.channels.get("e_y")
        if e is None:
            return {"rms_ey_m": math.nan, "max_ey_m": math.nan, "samples": 0}
        from plant.measures import window_measures

        return window_measures(e, self.measurement_start_tick, finite_only=True)

    def frames(self) -> np.ndarray:
        """The samples in the loop's frame layout (n, N_CHANNELS); channels the file lacks
        are zero."""
        from plant import channels as ch

        out = np.zeros((self.n_ticks, ch.N_CHANNELS))
        for name, arr in self.channels.items():
            i = ch.INDEX.get(name)
            if i is not None:
                out[:, i] = arr
        return out


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _header_crc_ok(buf: bytes, end: int, h: dict) -> bool | None:
    """None for a header written before it had a ``crc32`` (it cannot be checked); else
    whether the CRC-32 of the record's bytes before its last key ``crc32`` matches."""
    if "crc32" not in h:
        return None
    crc = h["crc32"]
    if not _is_int(crc):
        return False
    lo = max(0, end - 16)
    i = bytes(buf[lo:end]).rfind(_CRC_KEY)
    if i < 0:
        return False
    i += lo
    return bytes(buf[i + len(_CRC_KEY) : end]) == msgpack.packb(crc) and \
        zlib.crc32(buf[:i]) == crc


def _check_header(h: dict) -> tuple[str | None, bool]:
    """(problem, fatal): a format or version that is not ours is fatal (another reader's
    file); anything else wrong is damage, and the blocks are read without it."""
    if h.get("format") != FORMAT:
        return f"format is {h.get('format')!r}, not {FORMAT!r}", True
    if h.get("version") != VERSION:
        return (f"format version {h.get('version')!r} is not supported "
                f"(this reader: {VERSION})"), True
    rate = h.get("rate_hz")
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not \
            0 < rate <= MAX_RATE_HZ:
        return f"rate_hz {rate!r} is not a number in (0, {MAX_RATE_HZ:g}]", False
    chans = h.get("channels")
    if not isinstance(chans, dict) or not chans or not all(isinstance(k, str) for k in chans):
        return "channels is not a mapping of channel names to units", False
    if len(chans) > MAX_CHANNELS:
        return f"it lists {len(chans)} channels (at most {MAX_CHANNELS})", False
    return None, False


def _read_header(buf: bytes) -> tuple[dict | None, int, str | None, bool]:
    """(header, end, problem, fatal) of the file's first record, decoded from at most
    MAX_HEADER_BYTES. ``problem`` None: a good header ending at ``end``."""
    head = memoryview(buf)[:MAX_HEADER_BYTES]
    up = msgpack.Unpacker(raw=False, strict_map_key=False, max_buffer_size=len(head) + 64,
                          max_map_len=MAX_HEADER_MAP, max_array_len=MAX_HEADER_MAP)
    up.feed(head)
    try:
        h = up.unpack()
        end = up.tell()
    except msgpack.OutOfData:
        if len(buf) > MAX_HEADER_BYTES:
            return None, 0, f"no header ends within {MAX_HEADER_BYTES} bytes", False
        return None, 0, f"file ends inside the header (at byte {len(buf)})", False
    except Exception as exc:  # noqa: BLE001 - any decode failure: the header is damaged
        m = re.match(r"(\d+) exceeds max_(map|array)_len", str(exc))
        if m:
            return None, 0, (f"a {'map' if m.group(2) == 'map' else 'list'} of {m.group(1)} "
                             f"entries in the header (at most {MAX_HEADER_MAP})"), False
        return None, 0, f"the header does not decode ({type(exc).__name__})", False
    if not isinstance(h, dict) or h.get("kind") != "header":
        return None, 0, "the first record is not a header", False
    if _header_crc_ok(buf, end, h) is False:
        return h, end, "the header fails its checksum", False
    problem, fatal = _check_header(h)
    return h, end, problem, fatal


def _check_block(r: dict) -> str | None:
    for key in ("index", "tick0", "n"):
        if not _is_int(r.get(key)) or r[key] < 0:
            return f"{key} {r.get(key)!r} is not a whole number >= 0"
    data = r.get("data")
    if not isinstance(data, dict) or not data:
        return "data is not a mapping of channels"
    if len(data) > MAX_CHANNELS:
        return f"{len(data)} channels (at most {MAX_CHANNELS})"
    want = r["n"] * SAMPLE.itemsize
    for name, b in data.items():
        if not isinstance(name, str) or not isinstance(b, bytes):
            return f"channel {name!r} is not named bytes"
        if len(b) != want:
            return f"channel {name!r} has {len(b)} bytes, expected {want}"
    return None


def _unpacker(buf: bytes, pos: int) -> msgpack.Unpacker:
    """An unpacker over buf[pos:] (fed once; records are then taken one by one)."""
    up = msgpack.Unpacker(
        raw=False, strict_map_key=False, max_buffer_size=2 * (len(buf) - pos) + 64,
        use_list=True,
    )
    up.feed(memoryview(buf)[pos:])
    return up


def _decode_one(buf: bytes, pos: int) -> tuple[Any, int]:
    """Decode the record starting at ``pos``; return it and the offset after it.
    Raises msgpack.OutOfData when the bytes end inside the record, ValueError (or another
    decode error) when they are not valid msgpack."""
    up = _unpacker(buf, pos)
    obj = up.unpack()
    return obj, pos + up.tell()


def _resync(buf: bytes, pos: int) -> int | None:
    """The next offset > pos where an lrsim record may start (a fixmap whose first key is
    "kind"), or None."""
    i = buf.find(_KIND_KEY, pos + 1)
    while i != -1:
        start = i - 1
        if start > pos and 0x81 <= buf[start] <= 0x8F:
            return start
        i = buf.find(_KIND_KEY, i + 1)
    return None


def _blocks_run_crc(buf: bytes, pos: int, prefer: Any) -> int | None:
    """The header_crc32 that most blocks after ``pos`` carry (``prefer`` on a tie), or
    None when none carries one (files written before it existed)."""
    from collections import Counter

    key = b"\xacheader_crc32"
    seen: Counter = Counter()
    i = buf.find(key, pos)
    while i != -1 and len(seen) < 1000:
        up = msgpack.Unpacker()
        up.feed(buf[i + len(key) : i + len(key) + 9])
        try:
            v = up.unpack()
        except Exception:  # noqa: BLE001 - a damaged value: not counted
            v = None
        if _is_int(v):
            seen[v] += 1
        i = buf.find(key, i + 1)
    if not seen:
        return None
    top = max(seen.values())
    return prefer if seen.get(prefer) == top else seen.most_common(1)[0][0]


def _spans(ticks: list[tuple[int, int]]) -> str:
    """'a..b, c..d' of [k0, k0 + n) pieces, adjacent ones merged, at most five shown."""
    merged: list[list[int]] = []
    for k0, n in sorted(ticks):
        if merged and k0 <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], k0 + n)
        else:
            merged.append([k0, k0 + n])
    text = ", ".join(f"{a}..{b - 1}" for a, b in merged[:5])
    return text + (f" and {len(merged) - 5} more" if len(merged) > 5 else "")


def _rate_from_t(t: np.ndarray) -> float | None:
    """The tick rate that channel t (t_k = k * dt) was written with, or None."""
    k = np.flatnonzero(np.isfinite(t))
    k = k[k > 0]
    if not k.size or not t[k[-1]] > 0:
        return None
    rate = float(k[-1] / t[k[-1]])
    for cand in (float(f"{rate:.9g}"), rate):
        if 0 < cand <= MAX_RATE_HZ and np.allclose(t[k], k / cand, rtol=1e-9, atol=0):
            return cand
    return None


def _read_bytes(p: Path) -> bytes:
    """The file's bytes: only a regular file, and at most MAX_FILE_BYTES of it (a device
    such as /dev/zero would otherwise be read until memory runs out)."""
    import stat

    try:
        st = p.stat()
        if p.is_dir():
            raise RunFileError(f"{p}: is a folder, not a run file (give one of its .lrrun "
                               "files)")
        if not stat.S_ISREG(st.st_mode):
            raise RunFileError(f"{p}: not a regular file (a run file is a .lrrun file)")
        if st.st_size > MAX_FILE_BYTES:
            raise RunFileError(f"{p}: {st.st_size} bytes, larger than any run file "
                               f"(at most {MAX_FILE_BYTES})")
        with open(p, "rb") as f:
            return f.read(MAX_FILE_BYTES + 1)[:MAX_FILE_BYTES]
    except FileNotFoundError:
        raise RunFileError(f"{p}: no such run file") from None
    except OSError as exc:
        raise RunFileError(f"{p}: cannot read: {exc.strerror or exc}") from None


def read_run(path: str | Path) -> RunData:
    """Read a run file, whole, torn or damaged. Raises RunFileError only when nothing in it
    can be trusted (no header and no intact block, or another format's header); every other
    problem becomes a note and the data that can be trusted is returned.

    A damaged header (it fails its checksum, does not decode, or says something impossible)
    loses the run's configuration and description, not its samples: the blocks carry their
    own channel names and checksums, the tick rate is recovered from channel t and the
    measurement start from its event, and the notes say so."""
    p = Path(path)
    buf = _read_bytes(p)
    if not buf:
        raise RunFileError(f"{p}: empty file (the run wrote nothing)")
    header, pos, hdr_problem, fatal = _read_header(buf)
    if (header is not None and not hdr_problem and "crc32" not in header
            and _blocks_run_crc(buf, pos, None) is not None):
        # Blocks that carry header_crc32 were written with a header that ends in its crc32:
        # a header that decodes without one was cut short by a damaged length, not old.
        hdr_problem = "the header has no checksum although its blocks carry one: it is damaged"
    if hdr_problem and fatal:
        raise RunFileError(f"{p}: not an lrsim run file v{VERSION}: {hdr_problem}")
    if hdr_problem:
        first = _resync(buf, 0) if header is None else pos
        if first is None or first >= len(buf):
            if hdr_problem.startswith("file ends inside the header"):
                raise RunFileError(f"{p}: {hdr_problem}")
            raise RunFileError(f"{p}: not an lrsim run file ({hdr_problem}; no block follows)")
        pos = first
    first_record = pos
    names: list[str] | None = None if hdr_problem else list(header["channels"])
    # No tick can lie beyond the run's length, nor beyond what the bytes could hold (8 bytes
    # per sample): tick0 is outside the checksum, and a flipped bit there must not make the
    # reader allocate terabytes of NaN.
    max_ticks = len(buf) // SAMPLE.itemsize
    run_map = header.get("run") if header is not None and not hdr_problem else None
    n_hdr = run_map.get("n_ticks") if isinstance(run_map, dict) else None
    if _is_int(n_hdr) and 0 <= n_hdr < max_ticks:
        max_ticks = n_hdr
    notes: list[str] = []
    events: list[dict] = []
    footer: dict | None = None
    pieces: list[tuple[int, int, dict]] = []  # (tick0, n, data)
    seen: list[str] = []  # channel names the blocks hold, in order of first appearance
    bad: list[tuple[int, int]] = []
    damaged = bool(hdr_problem)
    # The run the blocks must belong to: the header_crc32 most of them carry (blocks
    # written since it exists carry their header's crc32); a header that is not the one they
    # were written with is said so.
    own = header.get("crc32") if header is not None and not hdr_problem else None
    run_crc = _blocks_run_crc(buf, pos, own)
    if _is_int(own) and _is_int(run_crc) and own != run_crc:
        notes.append(f"the header (crc32 {own}) is not the one the blocks were written with "
                     f"(their header_crc32 {run_crc}): it was replaced or edited")
        damaged = True
    next_tick = 0
    next_index = 0
    end = len(buf)
    up: msgpack.Unpacker | None = None
    base = pos
    while pos < end:
        start = pos
        if up is None:
            up, base = _unpacker(buf, start), start
        try:
            rec = up.unpack()
            pos = base + up.tell()
            err = None
        except msgpack.OutOfData:
            rec, err = None, "torn"
        except Exception as exc:  # noqa: BLE001 - corrupt bytes: report and resync
            rec, err = None, f"undecodable bytes ({type(exc).__name__})"
        if err is None:
            if not isinstance(rec, dict) or not isinstance(rec.get("kind"), str):
                err = "a record that is not a map with a kind"
            elif footer is not None:
                notes.append(f"byte {start}: a {rec['kind']!r} record after the footer, ignored")
                damaged = True
                continue
            elif rec["kind"] == "block":
                why = _check_block(rec)
                if not why and rec["tick0"] + rec["n"] > max_ticks:
                    why = f"ticks {rec['tick0']}.. beyond the run's {max_ticks}"
                hc = rec.get("header_crc32")
                if not why and _is_int(hc) and _is_int(run_crc) and hc != run_crc:
                    notes.append(f"byte {start}: block {rec['index']} (ticks {rec['tick0']}.."
                                 f"{rec['tick0'] + rec['n'] - 1}) belongs to another run "
                                 f"(header_crc32 {hc}, this run's {run_crc}), ignored")
                    damaged = True
                    continue
                if why:
                    err = f"a bad block ({why})"
                else:
                    k0, n = rec["tick0"], rec["n"]
                    if rec["index"] != next_index:
                        notes.append(
                            f"byte {start}: block index {rec['index']}, expected {next_index}"
                        )
                    if k0 < next_tick:
                        notes.append(f"byte {start}: block at tick {k0} overlaps, ignored")
                        damaged = True
                        continue
                    if k0 > next_tick:
                        notes.append(f"ticks {next_tick}..{k0 - 1} are missing (NaN)")
                        bad.append((next_tick, k0))
                        damaged = True
                    crc = rec.get("crc32")
                    if _is_int(crc):
                        c = 0
                        for b in rec["data"].values():
                            c = zlib.crc32(b, c)
                        if c != crc:
                            notes.append(
                                f"byte {start}: block {rec['index']} (ticks {k0}..{k0 + n - 1})"
                                " fails its checksum: samples were altered"
                            )
                            bad.append((k0, k0 + n))
                            damaged = True
                    for name in rec["data"]:
                        if name not in seen and len(seen) < MAX_CHANNELS:
                            seen.append(name)
                    pieces.append((k0, n, rec["data"]))
                    next_tick = k0 + n
                    next_index = rec["index"] + 1
                    continue
            elif rec["kind"] == "event":
                if _is_int(rec.get("tick")) and isinstance(rec.get("name"), str):
                    events.append(rec)
                    continue
                err = "a bad event record"
            elif rec["kind"] == "footer":
                footer = rec
                continue
            else:
                notes.append(f"byte {start}: unknown record kind {rec['kind']!r}, ignored")
                continue
        nxt = _resync(buf, start)
        if err == "torn" and nxt is None:
            notes.append(
                f"file ends mid-record at byte {end} (the last {end - start} bytes, from byte "
                f"{start}, are an incomplete record)"
            )
            break
        damaged = True
        if nxt is None:
            notes.append(f"byte {start}: {'torn record' if err == 'torn' else err}; "
                         f"nothing readable in the last {end - start} bytes")
            break
        what = "a record that does not decode" if err == "torn" else err
        notes.append(f"byte {start}: {what}; skipped {nxt - start} bytes to byte {nxt}")
        pos = nxt
        up = None

    if hdr_problem and not pieces:
        raise RunFileError(f"{p}: not an lrsim run file ({hdr_problem}; no intact block)")
    if names is None:
        names = list(seen)
    else:
        gone = [c for c in names if c not in seen]
        extra = [c for c in seen if c not in names]
        if pieces and gone:
            notes.append(f"the header lists channel(s) {', '.join(gone)} that no block "
                         "holds: left out")
            damaged = True
            names = [c for c in names if c in seen]
        if extra:
            notes.append(f"blocks hold channel(s) {', '.join(extra)} that the header does not "
                         "list: ignored")
    missing: dict[str, list[tuple[int, int]]] = {}
    for k0, n, data in pieces:
        for name in names:
            if name not in data:
                missing.setdefault(name, []).append((k0, n))
    for name, where in missing.items():
        notes.append(f"channel {name!r} is missing from {len(where)} block(s), ticks "
                     f"{_spans(where)} (NaN there)")
        damaged = True

    if footer is None:
        notes.append(f"no footer: the run did not end cleanly ({next_tick} ticks on disk)")
    else:
        ft = footer.get("ticks")
        if _is_int(ft) and ft != next_tick:
            notes.append(f"footer says {ft} ticks, the file holds {next_tick}")
            if ft > next_tick:
                damaged = True

    channels: dict[str, np.ndarray] = {}
    for name in names:
        arr = np.full(next_tick, np.nan)
        for k0, n, data in pieces:
            b = data.get(name)
            if b is not None:
                arr[k0 : k0 + n] = np.frombuffer(b, dtype=SAMPLE)
        channels[name] = arr
    odd = np.zeros(next_tick, dtype=bool)
    for arr in channels.values():
        odd |= ~np.isfinite(arr)
    for a, b in bad:
        odd[a:b] = False
    for where in missing.values():
        for k0, n in where:
            odd[k0 : k0 + n] = False
    if odd.any():
        from sessions.intact import ranges_text

        notes.append(f"ticks {ranges_text(odd)} hold NaN or inf samples under valid checksums "
                     "(written so; identification leaves them out)")
    if not hdr_problem:
        notes[:0] = _header_notes(header, next_tick)
    if hdr_problem:
        header = _recovered_header(p, header, hdr_problem, first_record, channels, events,
                                   notes)
    complete = bool(footer is not None and footer.get("complete") is True and not damaged)
    return RunData(
        path=str(p), header=header, channels=channels, events=events, footer=footer,
        complete=complete, notes=notes, damaged=damaged, blocks=len(pieces), bad_ticks=bad,
        header_damaged=hdr_problem,
    )


def _header_notes(h: dict, ticks: int) -> list[str]:
    """What a good header says that cannot be so (the readers that need it refuse it)."""
    out = []
    run = h.get("run")
    if not isinstance(h.get("config"), dict):
        out.append("the header's config is not a mapping: the run's configuration is lost")
    if not isinstance(run, dict):
        return [*out, "the header's run is not a mapping: the run's description is lost"]
    seed = run.get("seed")
    if "seed" in run and not (_is_int(seed) and 0 <= seed <= SEED_MAX):
        out.append(f"the header's seed {seed!r} is not a seed (0..2**64 - 1)")
    n = run.get("n_ticks")
    n = n if _is_int(n) and n >= 0 else ticks
    k = run.get("measurement_start_tick")
    if "measurement_start_tick" in run and not (_is_int(k) and 0 <= k <= max(n, ticks)):
        out.append(f"the header's measurement_start_tick {k!r} is beyond the run's "
                   f"{max(n, ticks)} ticks")
    return out


def _recovered_header(p: Path, damaged: dict | None, why: str, first: int,
                      channels: dict[str, np.ndarray], events: list[dict],
                      notes: list[str]) -> dict:
    """The header of a file whose own header is damaged, from what the blocks and events
    hold: channels and units, the tick rate (channel t), the measurement start (its event).
    The configuration and the run's description are lost; the first note says so."""
    from plant.channels import UNITS

    rate = _rate_from_t(channels["t"]) if "t" in channels else None
    how = "from channel t"
    if rate is None:
        r = damaged.get("rate_hz") if isinstance(damaged, dict) else None
        if isinstance(r, (int, float)) and not isinstance(r, bool) and 0 < r <= MAX_RATE_HZ:
            rate, how = float(r), "as the damaged header says (unchecked)"
        else:
            raise RunFileError(f"{p}: not an lrsim run file ({why}; the tick rate is lost: "
                               "no block holds channel t)")
    run: dict[str, Any] = {}
    starts = [e["tick"] for e in events if e.get("name") == "measurement_start"]
    if starts:
        run["measurement_start_tick"] = starts[0]
    n = len(next(iter(channels.values()))) if channels else 0
    notes.insert(0, (
        f"the header (bytes 0..{first - 1}) is damaged ({why}): the run's configuration and "
        f"description are lost; {n} ticks of {len(channels)} channels recovered from the "
        f"blocks' own names and checksums, tick rate {rate:g} Hz {how}, measurement start "
        + (f"tick {starts[0]} from its event" if starts else "unknown (no event)")))
    return {"kind": "header", "format": FORMAT, "version": VERSION, "rate_hz": rate,
            "channels": {c: UNITS.get(c, "") for c in channels}, "run": run,
            "recovered_from_blocks": True}


def read_run_file(path) -> RunData:
    """``read_run`` for a command's input: a missing path and any reader failure are one
    ``UsageError`` line naming the file (the analysis and the fit read runs this way)."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{p}: is a folder, not a run file (give its .lrrun files, e.g. "
                         f"{p / '*.lrrun'}; lrsim analyze reads a folder)")
    if not p.exists():
        raise UsageError(f"{p}: no such run file")
    try:
        return read_run(p)
    except UsageError:
        raise
    except Exception as exc:  # noqa: BLE001 - any reader failure is "not a run file"
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UsageError(f"{p}: not a readable run file: {msg}") from None
