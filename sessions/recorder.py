"""The recorder sink: every tick of a run goes to a ``.lrrun`` file that survives crashes.

The recorder listens to the loop's frame blocks (``timing.block_s``, 0.5 s): it costs nothing
per tick. Each block is copied to a bounded pending queue; a writer thread wakes every
``poll_s`` (0.1 s), encodes and writes whatever is pending and then fsyncs once (group
commit): a real-time run is on disk within 0.5 s + 0.1 s + one fsync of its ticks, and a fast
headless run is neither woken per block nor made to pay an fsync per block. The footer is
written on every ending the loop sees (normal, abort, Ctrl-C, exception); a kill -9 leaves a
torn file that the reader keeps.
"""

from __future__ import annotations

import collections
import contextlib
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np

from plant import channels as ch
from plant.errors import UsageError
from plant.measures import block_ticks
from plant.protocols import Outcome, RunAborted, RunInfo, SinkBase
from sessions.files import fsync_dir
from sessions.runfile import (
    block_record,
    header_crc_of,
    make_header,
    pack_header,
    packb,
    utc_now,
)

#: Bytes kept free for the footer while a run records (a footer is a few KiB).
FOOTER_RESERVE = 64 * 1024


def check_new_recording(path: str | Path) -> Path:
    """A recording is never overwritten: refuse a path that exists, at once (exit 2); and
    say what is really wrong with one that cannot be made (a file where a parent folder
    belongs, a name too long, a folder that cannot be written)."""
    from sessions.outputs import check_folder, describe_os_error

    if str(path) == "":
        raise UsageError("--record: an empty path")
    p = Path(path)
    try:
        if p.exists() or p.is_symlink():
            raise UsageError(f"{p}: already exists; a recording is never overwritten")
    except OSError as exc:
        raise UsageError(f"{p}: {describe_os_error(exc)}") from None
    check_folder(p.parent, "recording's folder", target=p)
    if len(p.name.encode()) > _name_max(p.parent):
        raise UsageError(f"{p}: file name too long ({len(p.name.encode())} bytes)")
    return p


def _name_max(folder: Path) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


class Recorder(SinkBase):
    """Sink that records a run to ``path`` (refuses to overwrite an existing file).

    ``meta`` goes into the header's ``run`` map (subject, session, run number, kind, ...).
    """

    #: How long one wait for a stalled writer lasts (then it is counted again).
    stall_wait_s = 5.0

    def __init__(
        self,
        path: str | Path,
        meta: dict | None = None,
        *,
        queue_blocks: int = 256,
        poll_s: float = 0.1,
    ) -> None:
        self.path = check_new_recording(path)
        self.meta = dict(meta or {})
        self.poll_s = poll_s
        self._limit = queue_blocks
        self._pending: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._drained = threading.Condition()
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._file = None
        self._header_crc: int | None = None  # each block carries it (another run's: told)
        self._cols: list[tuple[str, int]] = []
        self._index = 0
        self._error: BaseException | None = None
        # writer statistics
        self.blocks_written = 0
        self.bytes_written = 0
        self.fsyncs = 0
        self.fsync_max_s = 0.0
        self.queue_max = 0
        self.stalls = 0
        self.closed = False
        self._good_end = 0  # the end of the last whole record on disk
        self._ticks_written = 0
        self._footer_saved = True
        self._reserve: Path | None = None

    # ------------------------------------------------------------------ sink hooks
    def start(self, run: RunInfo) -> None:
        check_new_recording(self.path)
        try:
            # exclusive: never overwrite, even in a race; unbuffered: what a failing disk
            # took is known to the byte (a full disk must not leave a torn record behind)
            f = open(self.path, "xb", buffering=0)
        except FileExistsError:
            raise UsageError(
                f"{self.path}: already exists; a recording is never overwritten"
            ) from None
        except OSError as exc:
            raise UsageError(f"{self.path}: cannot create: {exc.strerror or exc}") from None
        self._file = f
        header = make_header(run)
        header["run"].update(self.meta)
        try:
            raw = pack_header(header)
            self._header_crc = header_crc_of(raw)
            _write_all(f, raw)
            os.fsync(f.fileno())
        except OSError as exc:  # a full or failing disk before the first tick: say so
            f.close()
            self._file = None
            with contextlib.suppress(OSError):
                self.path.unlink()  # ours, and holds not even a whole header
            raise UsageError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        fsync_dir(self.path.parent)
        self.bytes_written = self._good_end = f.tell()
        self._ticks_written = 0
        self._cols = [(name, ch.INDEX[name]) for name in run.channels]
        self._col_index = np.array([i for _, i in self._cols])
        self._index = 0
        # A ring of block slots (the whole run, up to queue_blocks), touched now so that a
        # block never pays for fresh memory; the writer is never lapped (on_block waits).
        b = block_ticks(run.config.timing.block_s, run.timeline.rate_hz)
        slots = max(4, min(self._limit, -(-run.timeline.n_ticks // b)) + 2)
        self._ring = np.ones((slots, b, ch.N_CHANNELS))
        self._slots = list(self._ring)  # one view per slot, made once
        self._thread = threading.Thread(target=self._writer, name="lrsim-recorder", daemon=True)
        self._thread.start()

    def on_event(self, k: int, name: str, data: dict) -> None:
        rec = {"kind": "event", "tick": int(k), "name": name, **data}
        rec["kind"], rec["tick"], rec["name"] = "event", int(k), name
        self._put(rec)

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        if self._error is not None:
            raise RunAborted(f"recording to {self.path} failed: {self._error}")
        slot = self._index % len(self._ring)
        # Never lap the writer: a slot it has not written yet would be written later with
        # this block's samples under the old block's tick0 (and a valid CRC). A stalled disk
        # stalls the loop (late ticks are counted), it never corrupts the file.
        while self._index - self.blocks_written >= len(self._ring) - 1:
            if self._error is not None:
                raise RunAborted(f"recording to {self.path} failed: {self._error}")
            if self._thread is None or not self._thread.is_alive():
                raise RunAborted(f"recording to {self.path} failed: the writer stopped")
            self._wait_writer(len(self._ring) // 2)
        n = len(rows)
        dst = self._slots[slot]
        if n == len(dst):
            dst[...] = rows  # channels are picked by the writer
        else:
            dst[:n] = rows
        self._put(("block", self._index, k0, slot, n))
        self._index += 1

    def stats(self) -> dict:
        return {
            "recorder_blocks": self.blocks_written,
            "recorder_fsyncs": self.fsyncs,
            "recorder_fsync_max_s": self.fsync_max_s,
            "recorder_queue_max": self.queue_max,
            "recorder_stalls": self.stalls,
        }

    def close(self, outcome: Outcome) -> None:
        if self.closed or self._file is None:
            return
        self.closed = True
        with _sigint_deferred():  # an impatient second Ctrl-C must not cost the footer
            self._close(outcome)

    def _close(self, outcome: Outcome) -> None:
        footer = None
        try:
            footer = {
                "kind": "footer",
                "ticks": int(outcome.ticks),
                "complete": bool(outcome.complete),
                "reason": outcome.reason,
                "metrics": dict(outcome.metrics),
                "timing": dict(outcome.timing),
                "ended": utc_now(),
            }
            self._put(footer)
        finally:
            self._stopping = True
            self._wake.set()
            if self._thread is not None:
                self._thread.join()
            if self._error is not None:
                self._salvage(footer)
            self._free_reserve()
            self._file.close()
        if self._error is not None:
            err = self._error
            what = err.strerror or str(err) if isinstance(err, OSError) else str(err)
            raise UsageError(f"{self.path}: recording failed: {what}; the file keeps "
                             f"{self._ticks_written} ticks"
                             + ("" if self._footer_saved else " (no room for the footer)"))

    def _make_reserve(self) -> None:
        """Room for the footer on a disk that fills during the run: ``FOOTER_RESERVE`` real
        bytes in a hidden file beside the recording, given back (deleted) when the footer is
        written, or when the run ends. No room even for it: the run goes on without."""
        p = self.path.with_name(f".{self.path.name}.reserve")
        try:
            with open(p, "wb", buffering=0) as r:
                _write_all(r, bytes(FOOTER_RESERVE))
                os.fsync(r.fileno())
            self._reserve = p
        except OSError:
            with contextlib.suppress(OSError):
                p.unlink()

    def _free_reserve(self) -> None:
        if self._reserve is not None:
            with contextlib.suppress(OSError):
                self._reserve.unlink()
            self._reserve = None

    def _salvage(self, footer: dict | None) -> None:
        """After a failed write (a full disk): cut the torn record off, give back the
        reserve, then write the footer of what the file holds (if even then there is no
        room, the file ends after its last whole block, which the reader keeps)."""
        f = self._file
        self._footer_saved = False
        self._free_reserve()
        try:
            os.ftruncate(f.fileno(), self._good_end)
            f.seek(self._good_end)
        except OSError:
            return
        if footer is None:
            return
        err = self._error
        what = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        footer = {**footer, "ticks": self._ticks_written, "complete": False,
                  "reason": f"recording failed: {what}"}
        try:
            _write_all(f, packb(footer))
            os.fsync(f.fileno())
            self._footer_saved = True
        except OSError:
            with contextlib.suppress(OSError):
                os.ftruncate(f.fileno(), self._good_end)
                os.fsync(f.fileno())

    # ------------------------------------------------------------------ internals
    def _put(self, item: object) -> None:
        """Hand an item to the writer without waking it (it polls every ``poll_s``), so a
        fast headless run is not slowed by thread switches. Bounded: if the writer is
        ``queue_blocks`` behind (a stalled disk), wait for it (counted in the stats)."""
        q = self._pending
        q.append(item)
        n = len(q)
        if n > self.queue_max:
            self.queue_max = n
        if n > self._limit:
            self._wait_writer(self._limit // 2)

    def _wait_writer(self, behind: int) -> None:
        """A stalled disk: wake the writer and wait until it is at most ``behind`` blocks
        behind (counted in the stats; nothing is dropped)."""
        if self._thread is None or not self._thread.is_alive():
            return
        self.stalls += 1
        self._wake.set()
        with self._drained:
            self._drained.wait_for(
                lambda: self._error is not None
                or (len(self._pending) <= behind and self._index - self.blocks_written <= behind),
                timeout=self.stall_wait_s,
            )

    def _encode(self, item: object) -> bytes:
        if isinstance(item, tuple):
            _, index, k0, slot, n = item
            rows = self._ring[slot, :n]
            by_channel = np.ascontiguousarray(rows[:, self._col_index].T, dtype="<f8")
            cols = {name: by_channel[j] for j, (name, _) in enumerate(self._cols)}
            return packb(block_record(index, k0, cols, self._header_crc))
        return packb(item)  # an event or the footer

    def _writer(self) -> None:
        """Every ``poll_s`` (or when woken), write whatever is pending, then fsync once
        (group commit)."""
        f = self._file
        assert f is not None
        self._make_reserve()  # here, not in start: tick 0 must not wait for its fsync
        q = self._pending
        stop = False
        while not stop:
            self._wake.wait(self.poll_s)
            self._wake.clear()
            stop = self._stopping
            if not q:
                continue
            try:
                while q:
                    it = q.popleft()
                    if self._error is not None:
                        continue
                    data = self._encode(it)
                    _write_all(f, data)
                    self.bytes_written += len(data)
                    self._good_end += len(data)
                    if isinstance(it, tuple):
                        self.blocks_written += 1
                        self._ticks_written = it[2] + it[4]
                with self._drained:
                    self._drained.notify_all()
                if self._error is None:
                    t = time.perf_counter()
                    os.fsync(f.fileno())
                    dt = time.perf_counter() - t
                    self.fsyncs += 1
                    if dt > self.fsync_max_s:
                        self.fsync_max_s = dt
            except Exception as exc:  # noqa: BLE001 - a full disk: the run is told at next block
                self._error = exc
                with self._drained:
                    self._drained.notify_all()


def _write_all(f, data: bytes) -> None:
    """Write all of ``data`` to the unbuffered file ``f`` (a raw write may take part)."""
    view = memoryview(data)
    while view:
        n = f.write(view)
        if not n:
            raise OSError(f"short write to {getattr(f, 'name', 'the file')}")
        view = view[n:]


@contextlib.contextmanager
def _sigint_deferred():
    """Hold Ctrl-C, SIGTERM and SIGHUP while the footer is written (main thread only; a
    signal that is ignored stays ignored). They are not raised again here: the run is
    ending anyway, and raising from a sink's close would keep the loop from closing the
    other sinks (the loop remembers a SIGTERM or SIGHUP of its own)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old: dict[int, object] = {}
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is None or signal.getsignal(sig) is signal.SIG_IGN:
            continue
        try:
            old[sig] = signal.signal(sig, lambda signum, frame: caught.append(signum))
        except (ValueError, OSError):  # not allowed here (embedded interpreter)
            pass
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
