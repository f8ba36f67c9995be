"""The layers hold (app -> sessions -> io_devices | scenes | pilot_models -> plant, the
contract of pyproject.toml that `lint-imports` checks in CI), and the packaged defaults are
the config dataclasses' own defaults (the packages below app default to them)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BELOW_APP = ("plant", "pilot_models", "io_devices", "scenes", "sessions")


def test_lint_imports_keeps_the_layers():
    exe = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    res = subprocess.run([exe], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout[-2000:]
    assert "lrsim layers KEPT" in res.stdout


def test_no_module_below_app_imports_app_even_lazily():
    """import-linter sees imports inside functions too; this reads the graph it builds, so a
    lazy ``from app...`` deep in a function fails here with the module's name."""
    grimp = pytest.importorskip("grimp")
    graph = grimp.build_graph(*BELOW_APP, "app", exclude_type_checking_imports=True)
    offenders = sorted(
        (m, i) for pkg in BELOW_APP for m in graph.find_descendants(pkg) | {pkg}
        for i in graph.find_modules_directly_imported_by(m) if i.split(".")[0] == "app"
    )
    assert offenders == []


def test_the_packaged_defaults_are_the_dataclass_defaults():
    from app.config import load_config
    from sessions.config import Config

    assert load_config() == Config()
