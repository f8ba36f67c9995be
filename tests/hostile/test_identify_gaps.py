"""Issue 13, finding 6: one missing block in the run-in (ticks 250-299) made ``identify``
report VAF -inf with exit 0, and a NaN block that passes its CRC made ``analyze`` choose
ARX(1,1) with "mean VAF -inf %" (in the window: a LinAlgError traceback).

Identification now uses the intact part of the run around a gap (``sessions.intact``): the
stretches of finite samples joined, the rows of the run-in after each gap left out, or the
run is refused with a line that says why. Never a silent -inf."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.hostile.corpus import _nan_block, records
from tests.hostile.helpers import lrsim, one_line_error


def _damaged(run12, tmp_path, how: str):
    raw = run12.read_bytes()
    recs = records(raw)
    blocks = [r for r in recs if r.kind == "block"]
    if how == "missing-run-in":
        data = raw[: blocks[5].start] + raw[blocks[5].end :]
    elif how == "nan-run-in":
        data = _nan_block(recs, raw, 5)
    elif how == "missing-window":
        data = raw[: blocks[15].start] + raw[blocks[15].end :]
    elif how == "nan-window":
        data = _nan_block(recs, raw, 15)
    else:  # NaN in ticks 600..649, 750..799, 900..949, 1050..1099: no half of the window
        data = raw
        for i in (12, 15, 18, 21):
            data = _nan_block(records(data), data, i)
    d = tmp_path / how
    d.mkdir()
    p = d / "run.lrrun"
    p.write_bytes(data)
    return p


def _identify(path, *extra):
    res = lrsim("identify", path, "--json", *extra)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.splitlines()[-1])["runs"][0], res.stderr


@pytest.fixture(scope="module")
def intact_row(run12):
    return _identify(run12, "--nk", "9,9")[0]


@pytest.mark.parametrize("how", ["missing-run-in", "nan-run-in"])
def test_a_gap_in_the_run_in_leaves_the_window_whole(run12, tmp_path, intact_row, how):
    row, err = _identify(_damaged(run12, tmp_path, how), "--nk", "9,9")
    assert math.isfinite(row["vaf"]) and row["stable"]
    assert row["n_samples"] == intact_row["n_samples"] == 700
    # the same rows; the model is simulated from tick 300 instead of 0: the same fit
    assert abs(row["vaf"] - intact_row["vaf"]) < 0.05
    np.testing.assert_allclose(row["a"], intact_row["a"], rtol=0, atol=1e-12)
    assert "ticks 250..299 are not finite" in err and "700 of the 700 window samples" in err


@pytest.mark.parametrize("how", ["missing-window", "nan-window"])
def test_a_gap_in_the_window_is_fitted_around(run12, tmp_path, how):
    """The least squares over ticks 500..749 and 900..1199 (100 ticks of run-in after the
    gap at 750..799) are the least squares of the intact run over those very rows."""
    from pilot_models.arx import fit_arx
    from sessions.runfile import read_run

    p = _damaged(run12, tmp_path, how)
    row, err = _identify(p, "--nk", "9,9")
    assert row["n_samples"] == 550 and math.isfinite(row["vaf"]) and row["stable"]
    assert "ticks 750..799 are not finite" in err and "ticks 500..749, 900..1199" in err
    g = read_run(run12).channels
    rows = np.zeros(700, dtype=bool)
    rows[:250] = rows[400:] = True
    m = fit_arx(g["u"], g["f_t"], g["e_y"], 4, 3, 9, start=500, rows=rows)
    np.testing.assert_allclose(row["a"], m.a, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(row["b_ey"], m.b_ey, rtol=1e-9, atol=1e-12)
    assert m.n_samples == 550
    # and the delay search (the default) runs over the same rows without a -inf
    row2, _ = _identify(p)
    assert math.isfinite(row2["vaf"]) and row2["n_samples"] == 550


def test_too_little_left_is_refused_in_one_line(run12, tmp_path):
    p = _damaged(run12, tmp_path, "most")
    msg = one_line_error(lrsim("identify", p), "identify")
    assert "ticks 600..649, 750..799, 900..949, 1050..1099 are not finite" in msg
    assert "not identified" in msg and "fewer than 50%" in msg


@pytest.mark.parametrize("how", ["nan-run-in", "nan-window", "most"])
def test_analyze_never_prints_minus_inf(run12, tmp_path, how):
    p = _damaged(run12, tmp_path, how)
    res = lrsim("analyze", p.parent, "--out", tmp_path / "out", "--na", "4", "--nb", "3")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "inf" not in res.stdout, res.stdout
    if how == "most":
        assert "0 measurement runs, 1 left out" in res.stdout
        assert "left out: ticks 600..649" in res.stderr
    else:
        vaf = float(res.stdout.split("mean VAF ")[1].split(" %")[0])
        assert 70 < vaf < 100, res.stdout


def test_an_undefined_mean_vaf_says_why():
    from app.commands.analyze import _mean_vaf

    g = {"vaf_mean": float("-inf"), "fits": [{"vaf": None}, {"vaf": 80.0}]}
    assert _mean_vaf(g) == ("undefined: 1 of 2 fitted models blow up when simulated "
                            "(unstable)")
    assert _mean_vaf({"vaf_mean": 81.25}) == "81.2 %"


def test_the_pilot_fit_reads_the_intact_stretch(run12, tmp_path):
    from plant import channels as ch
    from sessions.fitting import NEEDED, load_fit_run

    r = load_fit_run(_damaged(run12, tmp_path, "missing-run-in"))
    assert r.n == 900 and r.start == 200  # ticks 300..1199, the window from tick 500
    assert np.isfinite(r.frames[:, [ch.INDEX[c] for c in NEEDED]]).all()
