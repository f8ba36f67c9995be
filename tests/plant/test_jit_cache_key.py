"""The compile cache's key (plant.jit): it must change with every file a kernel's compiled
code depends on, and only with those (a docstring of pilot_models.fit recompiled every
kernel, ~40 s)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from plant import jit

ROOT = Path(jit.__file__).resolve().parent.parent


@pytest.fixture()
def tree(tmp_path: Path) -> Path:
    """A copy of the project's kernel packages (what the key reads)."""
    for d in ("plant", "pilot_models", "scenes"):
        shutil.copytree(ROOT / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def _edit(path: Path, text: str = "\n# an edit\n") -> None:
    path.write_text(path.read_text("utf-8") + text, "utf-8")


def test_copy_keys_as_the_project() -> None:
    assert jit._digest(ROOT) == jit._digest(ROOT)
    assert jit.numba.config.CACHE_DIR.endswith("numba-" + jit._digest()) or \
        jit.os.environ.get("NUMBA_CACHE_DIR")


@pytest.mark.parametrize("name", ["pilot_models/fit.py", "pilot_models/theory.py",
                                  "pilot_models/order.py", "plant/checks.py"])
def test_editing_a_file_no_kernel_reaches_keeps_the_cache(tree: Path, name: str) -> None:
    before = jit._digest(tree)
    p = tree / name
    p.write_text(p.read_text("utf-8").replace('"""', '"""A docstring edit. ', 1), "utf-8")
    assert jit._digest(tree) == before


@pytest.mark.parametrize("name", [
    "pilot_models/fit_kernels.py",  # defines kernels
    "pilot_models/model_pilot.py",  # defines kernels, called from fit_kernels
    "plant/lti.py",  # no kernel, imported by kernel modules
    "plant/channels.py",  # column numbers frozen into compiled code
    "pilot_models/fit_names.py",  # imported by fit_kernels
    "plant/jit.py",  # the decorator itself
])
def test_editing_a_file_kernels_depend_on_invalidates_the_cache(tree: Path, name: str) -> None:
    before = jit._digest(tree)
    _edit(tree / name)
    assert jit._digest(tree) != before


def test_a_lazy_multi_line_import_is_followed(tree: Path) -> None:
    """An import inside a function, parenthesised over lines with comments, of a module no
    other kernel file imports: editing that module changes the key."""
    (tree / "pilot_models" / "extra_a.py").write_text("X = 1\n", "utf-8")
    (tree / "pilot_models" / "extra_b.py").write_text("Y = 2\n", "utf-8")
    _edit(tree / "pilot_models" / "fit_kernels.py",
          "\n\ndef _lazy():\n    from pilot_models import (  # lazily\n        order,  # c\n"
          "        extra_a,\n    )\n    import pilot_models.extra_b as b\n"
          "    return order, extra_a, b\n")
    files = {str(f.relative_to(tree)) for f in jit.kernel_files(tree)}
    assert {"pilot_models/extra_a.py", "pilot_models/extra_b.py",
            "pilot_models/order.py"} <= files
    before = jit._digest(tree)
    _edit(tree / "pilot_models" / "extra_a.py")
    assert jit._digest(tree) != before


def test_every_kernel_file_and_its_project_imports_are_covered() -> None:
    covered = {f.relative_to(ROOT).as_posix() for f in jit.kernel_files()}
    kernels = {p.relative_to(ROOT).as_posix() for d in ("plant", "pilot_models", "scenes")
               for p in (ROOT / d).glob("*.py") if "@njit" in p.read_text("utf-8")}
    assert kernels and kernels <= covered
    # the first-level project imports of each kernel file, read independently (ast)
    import ast

    for k in kernels:
        for node in ast.walk(ast.parse((ROOT / k).read_text("utf-8"))):
            mods = []
            if isinstance(node, ast.ImportFrom) and node.module:
                mods = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            for m in mods:
                f = ROOT / (m.replace(".", "/") + ".py")
                if re.match(r"(plant|pilot_models|scenes)\b", m) and f.is_file():
                    assert f.relative_to(ROOT).as_posix() in covered, (k, m)
    assert "pilot_models/fit.py" not in covered
