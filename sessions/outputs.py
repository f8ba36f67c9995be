"""What a command may write over: the one rule for every file lrsim writes (issue 13).

A command may replace its own earlier output (re-running ``lrsim reproduce fig6 --out
out/fig6`` must work), never a file it did not write (a run file, a PDF that happens to sit
there) unless ``--force``, and never, even with ``--force``, a run file (``.lrrun`` or a file
that starts like one) or the command's own input.

"Its own earlier output" is known from a manifest, ``.lrsim-outputs.json``, in each folder lrsim
writes into: per file name the writer (``reproduced figure``, ``analysis report``, ``learning
curve``), the size and the SHA-256 of what it wrote. A listed file whose bytes are unchanged may
be replaced by the same writer; anything else needs ``--force``. The manifest is replaced
atomically; a damaged or foreign one counts as empty (so nothing is replaced without
``--force``) and is rewritten on the next write.

Every write goes through ``atomic_output`` (a temporary file beside the target, fsync, rename)
and a failing disk (full, read-only, a name too long) is a ``UsageError``: one line, exit 2.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path

from plant.errors import UsageError
from sessions.files import atomic_output, fsync_dir, write_atomic
from sessions.runfile import EXTENSION, utc_now

MANIFEST = ".lrsim-outputs.json"
_VERSION = 1
#: How a run file starts: a msgpack fixmap whose first key is "kind" and value "header".
_RUN_START = b"\xa4kind\xa6header"


def describe_os_error(exc: OSError) -> str:
    """``strerror`` of an OSError, or its text (an ``OSError`` from a library may have none)."""
    return exc.strerror or str(exc) or type(exc).__name__


def is_run_file(path: Path) -> bool:
    """A run file by name (``.lrrun``) or by its first bytes (a renamed one)."""
    if path.suffix.lower() == EXTENSION:
        return True
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError:
        return False
    return len(head) > 12 and head[0] & 0xF0 == 0x80 and head[1:13] == _RUN_START


def _sha256(path: Path) -> tuple[int, str]:
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
            size += len(chunk)
    return size, h.hexdigest()


def read_manifest(folder: Path) -> dict[str, dict]:
    """The manifest's files of ``folder``; {} when there is none or it is damaged."""
    try:
        raw = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return {}
    files = raw.get("files") if isinstance(raw, dict) else None
    if not isinstance(files, dict):
        return {}
    return {k: v for k, v in files.items() if isinstance(k, str) and isinstance(v, dict)}


def check_folder(path: str | Path, what: str = "output folder", *,
                 target: Path | None = None) -> Path:
    """``path`` as a folder to write into, created if needed; a file in the way (``path``
    or one of its parents), a missing permission or a full disk is one line (naming
    ``target``, the file to be written in it, if given)."""
    out = Path(path)
    if str(path) == "":
        raise UsageError(f"{what}: an empty path")
    try:
        for p in (out, *out.parents):
            if p.exists() or p.is_symlink():
                if not p.is_dir():
                    if target is not None:
                        raise UsageError(f"{target}: {p} is a file, not a folder")
                    whose = "" if p == out else f" (a parent of {out})"
                    raise UsageError(f"{p}: is a file, not a folder{whose}")
                break
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create the {what}: {describe_os_error(exc)}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        why = "permission denied"
        with contextlib.suppress(OSError, AttributeError):
            if os.statvfs(out).f_flag & os.ST_RDONLY:
                why = "read-only file system"
        raise UsageError(f"{out}: cannot write into this folder ({why})")
    return out


class Outputs:
    """The rule for one command's writes. ``writer`` names the command (or family of commands)
    that writes this kind of file (None: a single file the user names, as ``export --out``:
    an existing one always needs ``force``, no manifest); ``inputs`` are the files it reads
    (never written over)."""

    def __init__(self, writer: str | None, *, force: bool = False,
                 inputs: Iterable[str | Path] = (),
                 hint: str = "use --force to replace it") -> None:
        self.writer = writer
        self.force = force
        self.hint = hint
        self.inputs = [Path(p) for p in inputs]

    # ------------------------------------------------------------------ the rule
    def check(self, path: str | Path) -> Path:
        """``path`` if this command may write it now, else a ``UsageError`` saying why."""
        if str(path) == "":
            raise UsageError("an empty path")
        p = Path(path)
        try:
            return self._check(p)
        except OSError as exc:  # a name too long, a folder that cannot be read
            raise UsageError(f"{p}: {describe_os_error(exc)}") from None

    def _check(self, p: Path) -> Path:
        if p.name == MANIFEST:
            raise UsageError(f"{p}: lrsim's record of what it wrote here; choose another name")
        if p.is_dir():
            raise UsageError(f"{p}: is a folder; name a file")
        check_folder(p.parent, target=p)
        for src in self.inputs:
            with contextlib.suppress(OSError):
                if p.exists() and os.path.samefile(p, src):
                    raise UsageError(f"{p}: is this command's input; it is never written over "
                                     "(not even with --force)")
        if not p.exists():
            return p
        if is_run_file(p):
            raise UsageError(f"{p}: is a run file; a run file is never written over "
                             "(not even with --force)")
        if self.force or self.wrote(p):
            return p
        if self.writer is None:
            raise UsageError(f"{p}: already exists (use --force to overwrite)")
        raise UsageError(f"{p}: already exists and is not an unchanged lrsim {self.writer} "
                         f"({self.hint})")

    def wrote(self, p: Path) -> bool:
        """Whether ``p`` is, byte for byte, what this writer last wrote there."""
        if self.writer is None:
            return False
        entry = read_manifest(p.parent).get(p.name)
        if not entry or entry.get("writer") != self.writer:
            return False
        try:
            size, digest = _sha256(p)
        except OSError:
            return False
        return entry.get("size") == size and entry.get("sha256") == digest

    def record(self, paths: Iterable[Path]) -> None:
        """List ``paths`` (just written) in their folders' manifests."""
        if self.writer is None:
            return
        by_folder: dict[Path, list[Path]] = {}
        for p in paths:
            by_folder.setdefault(p.parent, []).append(p)
        for folder, ps in by_folder.items():
            files = read_manifest(folder)
            for p in ps:
                size, digest = _sha256(p)
                files[p.name] = {"writer": self.writer, "size": size, "sha256": digest,
                                 "written": utc_now()}
            text = json.dumps({"format": "lrsim-outputs", "version": _VERSION,
                               "files": files}, indent=1, sort_keys=True)
            try:
                write_atomic(folder / MANIFEST, text + "\n")
            except OSError as exc:
                raise UsageError(f"{folder / MANIFEST}: cannot write: "
                                 f"{describe_os_error(exc)}") from None

    # ------------------------------------------------------------------ writing
    @contextlib.contextmanager
    def file(self, path: str | Path) -> Iterator[Path]:
        """A temporary path to write ``path``'s content to; checked first, renamed over
        ``path`` atomically when the block ends, then listed in the manifest. A failing disk
        is a ``UsageError`` and leaves the old file as it was."""
        p = self.check(path)
        try:
            with atomic_output(p) as tmp:
                yield tmp
        except OSError as exc:
            raise UsageError(f"{p}: cannot write: {describe_os_error(exc)}") from None
        self.record([p])

    def write_text(self, path: str | Path, text: str) -> Path:
        with self.file(path) as tmp:
            tmp.write_text(text, encoding="utf-8")
        return Path(path)

    @contextlib.contextmanager
    def folder(self, out: str | Path) -> Iterator[Staging]:
        """A private staging folder inside ``out`` to write a set of files into; when the block
        ends, every file is checked (all before any is replaced), then each renamed into
        ``out`` and listed. ``Staging.final(p)`` is where a staged file ends up."""
        d = check_folder(out)
        stage = Staging(d)
        try:
            try:
                shutil.rmtree(stage.dir, ignore_errors=True)  # a stale one of a killed run
                stage.dir.mkdir()
                yield stage
                names = sorted(p.name for p in stage.dir.iterdir())
                targets = [self.check(d / n) for n in names]
                for n in names:
                    with open(stage.dir / n, "rb+") as f:
                        os.fsync(f.fileno())
            except OSError as exc:
                raise UsageError(f"{d}: cannot write: {describe_os_error(exc)}") from None
            for n, t in zip(names, targets):
                os.replace(stage.dir / n, t)
            fsync_dir(d)
            self.record(targets)
        finally:
            shutil.rmtree(stage.dir, ignore_errors=True)


class Staging:
    """The staging folder of ``Outputs.folder``."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.dir = out / f".lrsim-staging-{os.getpid()}"

    def final(self, p: str | Path) -> Path:
        return self.out / Path(p).relative_to(self.dir)
