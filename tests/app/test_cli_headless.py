"""``lrsim headless`` and ``lrsim reproduce fig6`` as a user runs them."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from pilot_models.batch import metrics, simulate
from tests import forkserver


def lrsim(*args, **kw):
    """``python -m app ARGS`` in its own process, forked from a warm server."""
    return forkserver.run(list(args), timeout=300, **kw)


def test_headless_json_paper_numbers_and_repeatable():
    out = {}
    for pilot in ("FB", "RLFF"):
        r = lrsim("headless", "--pilot", pilot, "--disturbance-std", "4", "--no-remnant", "--json")
        assert r.returncode == 0, r.stderr
        out[pilot] = json.loads(r.stdout.strip().splitlines()[-1])
    fb, rl = out["FB"], out["RLFF"]
    for key in ("pilot", "disturbance_std_deg", "remnant", "seed", "duration_s", "ticks",
                "rms_ey_m", "max_ey_m"):
        assert key in fb
    assert fb["ticks"] == 6000 and fb["remnant"] is False and fb["duration_s"] == 60.0
    assert fb["max_ey_m"] == pytest.approx(3.0, abs=0.05)
    assert 0.26 <= rl["max_ey_m"] <= 0.28
    again = lrsim("headless", "--pilot", "RLFF", "--no-remnant", "--json")
    assert json.loads(again.stdout.strip().splitlines()[-1]) == rl


def test_headless_remnant_seed_and_duration():
    a = lrsim("headless", "--seed", "5", "--duration", "20", "--json")
    b = lrsim("headless", "--seed", "6", "--duration", "20", "--json")
    ja, jb = (json.loads(x.stdout.strip().splitlines()[-1]) for x in (a, b))
    assert ja["ticks"] == 2000 and ja["remnant"] is True and ja["pilot"] == "RLFF"
    assert ja["rms_ey_m"] != jb["rms_ey_m"]
    human = lrsim("headless", "--pilot", "LFF")
    assert human.returncode == 0 and "RMS(e_y)" in human.stdout and "LFF" in human.stdout


def test_headless_json_reports_the_remnant_share(cfg):
    """var_remnant_over_var_u: var(n)/var(u) over the measurement window, the same number
    as the batch kernel's run of that seed; 0 without remnant."""
    from pilot_models.remnant import window_ratio

    r = lrsim("headless", "--pilot", "FB", "--seed", "4", "--json")
    j = json.loads(r.stdout.strip().splitlines()[-1])
    want = window_ratio(simulate(cfg, "FB", remnant=True, seed=4), cfg)
    assert j["var_remnant_over_var_u"] == pytest.approx(want, rel=1e-9)
    assert 0.1 < want < 0.25 and j["remnant_intensity"] == cfg.remnant.intensity
    off = lrsim("headless", "--pilot", "FB", "--no-remnant", "--json")
    assert json.loads(off.stdout.strip().splitlines()[-1])["var_remnant_over_var_u"] == 0.0


@pytest.mark.parametrize(
    "args, text",
    [
        (["--duration", "0"], "--duration 0.0: must be > 0 s"),
        (["--disturbance-std", "-1"], "--disturbance-std -1.0: must be within 0..90 deg"),
        (["--config", "/no/such.yaml"], "/no/such.yaml: no such config file"),
    ],
)
def test_headless_bad_input_exit_2(args, text):
    r = lrsim("headless", *args)
    assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr


def test_reproduce_fig6(tmp_path, cfg):
    r = lrsim("reproduce", "fig6", "--out", str(tmp_path), "--max", "4", "--step", "2")
    assert r.returncode == 0, r.stderr
    rows = list(csv.reader((tmp_path / "fig6.csv").open()))
    assert rows[0] == ["disturbance_std_deg", "FB", "RFF", "LFF", "RLFF"]
    assert [row[0] for row in rows[1:]] == ["0", "2", "4"]
    at4 = dict(zip(rows[0], map(float, rows[3])))
    assert at4["RLFF"] < at4["LFF"] < at4["RFF"] < at4["FB"]
    want = metrics(simulate(cfg, "LFF", remnant=False, gain=4.0), cfg)["max_ey_m"]
    assert at4["LFF"] == pytest.approx(want, abs=1e-6)
    assert (tmp_path / "fig6.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image as mpimg
    import numpy as np

    img = (mpimg.imread(tmp_path / "fig6.png")[..., :3] * 255).round()
    for rgb in ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)):  # 4 curves
        assert np.sum(np.all(np.abs(img - rgb) < 8, axis=-1)) > 50, rgb
    assert "FB" in r.stdout and "0.27" in r.stdout


def test_help_is_fast_and_lists_commands():
    """From a fresh interpreter (not the fork server): what a user's first call does."""
    def fresh(*args):
        return subprocess.run([sys.executable, "-m", "app", *args], capture_output=True,
                              text=True, timeout=60)

    r = fresh("--help")
    assert r.returncode == 0 and "headless" in r.stdout and "reproduce" in r.stdout
    r = fresh("headless", "--help")
    assert "--disturbance-std" in r.stdout


def test_headless_never_imports_pygame():
    code = (
        "import sys; from app.cli import main; main(['headless','--duration','1','--json']);"
        "print('pygame' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout.strip().splitlines()[-1] == "False"


def test_parser_build_imports_no_numba_nor_the_fit():
    """Every ``lrsim`` call builds the whole parser: ``fit``'s choices come from
    ``pilot_models.fit_names``, not from the fit (its numba kernels cost 0.3 s a call)."""
    code = (
        "import sys; from app.cli import build_parser; build_parser();"
        "heavy = [m for m in ('numba', 'pilot_models.fit', 'pilot_models.fit_kernels',"
        " 'scipy', 'matplotlib') if m in sys.modules]; print(heavy)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"


def test_fit_help_names_every_parameter_and_method():
    from pilot_models.fit import DEFAULT_METHOD, METHODS, NAMES
    from pilot_models.fit_kernels import NAMES as KERNEL_NAMES

    assert KERNEL_NAMES == NAMES
    r = subprocess.run([sys.executable, "-m", "app.cli", "fit", "--help"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    text = " ".join(r.stdout.split())
    for name in NAMES:
        assert name in text
    assert "{" + ",".join(METHODS) + "}" in text and f"default {DEFAULT_METHOD}" in text
