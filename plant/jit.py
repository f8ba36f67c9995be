"""The one numba decorator of the project: ``njit`` with an on-disk cache that is keyed by
the source of every kernel module and of everything they import.

Numba's own cache only checks the file of the function it compiled, so a changed callee in
another file (plant.task under pilot_models.batch, say) would leave a stale compiled caller.
Keying the cache folder by a digest of the kernels' sources makes every such change
recompile, and keeps compiled code out of the installed package.

The digest covers the files that define kernels (those that import this module) and,
transitively, every project module they import (a kernel freezes the globals it reads:
plant.channels' column numbers, model_pilot's offsets), found by parsing their imports.
Files outside that closure (pilot_models.fit, its docstring included) cannot change
compiled code, and editing them no longer recompiles every kernel (~40 s).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numba
from numba import njit as _njit

_ROOT = Path(__file__).resolve().parent.parent
#: Where kernels live: packages (every module) and single modules. A module here that
#: imports ``plant.jit`` defines kernels; the digest follows its imports anywhere in the
#: project.
KERNEL_SOURCES = ("plant", "pilot_models", "scenes/raster.py")
_MARK = "plant.jit"


def _candidates(root: Path) -> list[Path]:
    out = []
    for src in KERNEL_SOURCES:
        path = root / src
        out.extend(sorted(path.glob("*.py")) if path.is_dir() else [path])
    return out


def _module_file(root: Path, name: str, cache: dict[str, Path | None]) -> Path | None:
    """The project file of a dotted module name (a package's __init__), or None."""
    if name not in cache:
        base = os.path.join(root, *name.split("."))
        f = base + ".py" if os.path.isfile(base + ".py") else os.path.join(base, "__init__.py")
        cache[name] = Path(f) if os.path.isfile(f) else None
    return cache[name]


#: ``import a.b, c`` and ``from a.b import c, d`` (parenthesised over lines too), anywhere
#: in a file: a regular expression, not ``ast`` (parsing the closure cost 0.1 s of every
#: start-up); a docstring that quotes an import only widens the digest.
_IMPORT = re.compile(r"^[ \t]*(?:import[ \t]+([\w., \t]+)|from[ \t]+([\w.]+)[ \t]+import"
                     r"[ \t]*(\([^)]*\)|[^\n]*))", re.MULTILINE)


def _imports(root: Path, f: Path, tops: set[str], cache: dict[str, Path | None]
             ) -> set[Path]:
    """The project files ``f`` imports anywhere in its body (lazy imports included), with
    the __init__ of every package on the way (they run on import)."""
    names: set[str] = set()
    for plain, module, what in _IMPORT.findall(f.read_text("utf-8")):
        if plain:
            names.update(n.split()[0] for n in plain.split(",") if n.strip())
        elif not module.startswith("."):
            names.add(module)
            for n in re.sub(r"#[^\n]*", "", what).strip().strip("()").split(","):
                if n.strip():
                    names.add(f"{module}.{n.split()[0]}")
    out: set[Path] = set()
    for name in names:
        parts = name.split(".")
        if parts[0] not in tops:  # numpy, math, ...: not the project's
            continue
        for i in range(1, len(parts) + 1):
            m = _module_file(root, ".".join(parts[:i]), cache)
            if m is not None:
                out.add(m)
    return out


def kernel_files(root: Path = _ROOT) -> list[Path]:
    """The files the cache digest covers: every file of KERNEL_SOURCES that imports this
    module (it defines kernels) and the project files they import, transitively."""
    seen: set[Path] = set()
    tops = {e.name.removesuffix(".py") for e in os.scandir(root)
            if e.name.endswith(".py") or e.is_dir()}
    cache: dict[str, Path | None] = {}
    todo = [f for f in _candidates(root) if f.is_file() and _MARK in f.read_text("utf-8")]
    todo.append(root / "plant" / "jit.py")
    while todo:
        f = todo.pop()
        if f in seen or not f.is_file():
            continue
        seen.add(f)
        todo.extend(_imports(root, f, tops, cache) - seen)
    return sorted(seen)


def _digest(root: Path = _ROOT) -> str:
    h = hashlib.sha1(numba.__version__.encode())
    for f in kernel_files(root):
        h.update(str(f.relative_to(root)).encode())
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
