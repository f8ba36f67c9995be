"""The one numba decorator of the project: ``njit`` with an on-disk cache that is keyed by
the source of every kernel module.

Numba's own cache only checks the file of the function it compiled, so a changed callee in
another file (plant.task under pilot_models.batch, say) would leave a stale compiled caller.
Keying the cache folder by a digest of all kernel sources makes every change recompile, and
keeps compiled code out of the installed package.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
from numba import njit as _njit

_ROOT = Path(__file__).resolve().parent.parent
#: Packages (every module) and single modules that hold kernels.
KERNEL_SOURCES = ("plant", "pilot_models", "scenes/raster.py")


def _digest() -> str:
    h = hashlib.sha1(numba.__version__.encode())
    for src in KERNEL_SOURCES:
        path = _ROOT / src
        for f in sorted(path.glob("*.py")) if path.is_dir() else [path]:
            h.update(str(f.relative_to(_ROOT)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    base = os.environ.get("LRSIM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "lrsim"
    )
    return os.path.join(base, f"numba-{_digest()}")


if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = _cache_dir()


def njit(*args, **kwargs):
    """numba.njit with caching on (the project's cache folder, see above)."""
    kwargs.setdefault("cache", True)
    return _njit(*args, **kwargs)
