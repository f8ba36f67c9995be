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


def block_record(index: int, tick0: int, columns: dict[str, np.ndarray]) -> dict:
    """A block record: every channel as n little-endian float64, plus a CRC-32 of the
    channels' bytes concatenated in order (so an altered sample is found, not just a torn
    record)."""
    data = {name: (col if col.dtype == SAMPLE and col.flags.c_contiguous
                   else np.ascontiguousarray(col, dtype=SAMPLE)).tobytes()
            for name, col in columns.items()}
    n = len(next(iter(columns.values()))) if columns else 0
    crc = 0
    for b in data.values():
        crc = zlib.crc32(b, crc)
    return {"kind": "block", "index": index, "tick0": tick0, "n": n, "data": data, "crc32": crc}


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


def _check_header(h: Any) -> str | None:
    if not isinstance(h, dict) or h.get("kind") != "header":
        return "the first record is not a header"
    if h.get("format") != FORMAT:
        return f"format is {h.get('format')!r}, not {FORMAT!r}"
    if h.get("version") != VERSION:
        return f"format version {h.get('version')!r} is not supported (this reader: {VERSION})"
    rate = h.get("rate_hz")
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate > 0:
        return f"rate_hz {rate!r} is not a positive number"
    chans = h.get("channels")
    if not isinstance(chans, dict) or not chans or not all(isinstance(k, str) for k in chans):
        return "channels is not a mapping of channel names to units"
    return None


def _check_block(r: dict, names: list[str]) -> str | None:
    for key in ("index", "tick0", "n"):
        if not _is_int(r.get(key)) or r[key] < 0:
            return f"{key} {r.get(key)!r} is not a whole number >= 0"
    data = r.get("data")
    if not isinstance(data, dict):
        return "data is not a mapping"
    want = r["n"] * SAMPLE.itemsize
    for name in names:
        b = data.get(name)
        if not isinstance(b, bytes):
            return f"channel {name!r} is missing"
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


def read_run(path: str | Path) -> RunData:
    """Read a run file, whole or torn. Raises RunFileError only when there is no readable
    lrsim header at all; every other problem becomes a note and the data that can be
    trusted is returned."""
    p = Path(path)
    try:
        buf = p.read_bytes()
    except FileNotFoundError:
        raise RunFileError(f"{p}: no such run file") from None
    except OSError as exc:
        raise RunFileError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if not buf:
        raise RunFileError(f"{p}: empty file (the run wrote nothing)")
    try:
        header, pos = _decode_one(buf, 0)
    except msgpack.OutOfData:
        raise RunFileError(f"{p}: file ends inside the header (at byte {len(buf)})") from None
    except Exception as exc:  # noqa: BLE001 - any decode failure means "not a run file"
        raise RunFileError(f"{p}: not an lrsim run file ({type(exc).__name__})") from None
    problem = _check_header(header)
    if problem:
        raise RunFileError(f"{p}: not an lrsim run file v{VERSION}: {problem}")

    names = list(header["channels"])
    # No tick can lie beyond the run's length, nor beyond what the bytes could hold (8 bytes
    # per sample): tick0 is outside the checksum, and a flipped bit there must not make the
    # reader allocate terabytes of NaN.
    max_ticks = len(buf) // SAMPLE.itemsize
    n_hdr = header.get("run", {}).get("n_ticks") if isinstance(header.get("run"), dict) else None
    if _is_int(n_hdr) and 0 <= n_hdr < max_ticks:
        max_ticks = n_hdr
    notes: list[str] = []
    events: list[dict] = []
    footer: dict | None = None
    pieces: list[tuple[int, int, dict]] = []  # (tick0, n, data)
    bad: list[tuple[int, int]] = []
    damaged = False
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
                why = _check_block(rec, names)
                if not why and rec["tick0"] + rec["n"] > max_ticks:
                    why = f"ticks {rec['tick0']}.. beyond the run's {max_ticks}"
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
                        for name in rec["data"]:
                            b = rec["data"][name]
                            if isinstance(b, bytes):
                                c = zlib.crc32(b, c)
                        if c != crc:
                            notes.append(
                                f"byte {start}: block {rec['index']} (ticks {k0}..{k0 + n - 1})"
                                " fails its checksum: samples were altered"
                            )
                            bad.append((k0, k0 + n))
                            damaged = True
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
            arr[k0 : k0 + n] = np.frombuffer(data[name], dtype=SAMPLE)
        channels[name] = arr
    complete = bool(footer is not None and footer.get("complete") is True and not damaged)
    return RunData(
        path=str(p), header=header, channels=channels, events=events, footer=footer,
        complete=complete, notes=notes, damaged=damaged, blocks=len(pieces), bad_ticks=bad,
    )


def read_run_file(path) -> RunData:
    """``read_run`` for a command's input: a missing path and any reader failure are one
    ``UsageError`` line naming the file (the analysis and the fit read runs this way)."""
    p = Path(path)
    if not p.is_file():
        raise UsageError(f"{p}: no such run file")
    try:
        return read_run(p)
    except UsageError:
        raise
    except Exception as exc:  # noqa: BLE001 - any reader failure is "not a run file"
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UsageError(f"{p}: not a readable run file: {msg}") from None
