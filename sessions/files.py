"""Files that are never half-written, and JSON that any reader takes.

``atomic_output`` is the one way lrsim replaces a file (a session's sidecar, an export, a
learning curve, a report): write a temporary file beside it, fsync, rename, fsync the
folder, so a crash leaves the old file or the new one, never half of one.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def fsync_dir(folder: Path) -> None:
    """Make a rename or a new file in ``folder`` durable (best effort: not every file
    system lets a folder be fsynced)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_output(path: str | Path, *, replace: bool = True) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; when the block ends without an error it
    is fsynced and renamed over ``path`` (with ``replace=False`` an existing ``path`` is
    never replaced: ``FileExistsError``), otherwise it is removed."""
    path = Path(path)
    # bounded: a long name that fits must not fail for its temporary's longer one
    tmp = path.with_name(f".{path.stem[:64]}.tmp{os.getpid()}{path.suffix[:16]}")
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        if replace:
            os.replace(tmp, path)
        else:
            os.link(tmp, path)  # fails if path exists, even in a race
            os.unlink(tmp)
        fsync_dir(path.parent)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_atomic(path: str | Path, text: str) -> None:
    """Replace ``path`` with ``text`` (UTF-8), atomically."""
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def json_safe(obj: Any) -> Any:
    """Plain JSON values: NaN and infinities become null (JSON has no word for them),
    numpy scalars become Python numbers."""
    if hasattr(obj, "item") and not isinstance(obj, (list, tuple, dict, str)):
        try:
            obj = obj.item()
        except (TypeError, ValueError):
            pass
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj
