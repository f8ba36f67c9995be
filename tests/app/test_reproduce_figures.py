"""``lrsim reproduce fig1 | fig12 | all``: the CSVs hold the plant's own target and
disturbance (bit for bit), in the CSV layout of ``lrsim export``, with the paper's numbers."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from plant.task import disturbance, target

OLD_RUN = Path(__file__).resolve().parents[1] / "fixtures" / "v1_732bcd9_rlff_seed3.lrrun"
KNOT = 1852.0 / 3600.0


def _read(path):
    """(comment lines, names, array): the reader ``lrsim export`` CSVs are made for."""
    lines = path.read_text(encoding="utf-8").splitlines()
    comments = [s for s in lines if s.startswith("#")]
    assert lines[: len(comments)] == comments  # the comments come first, together
    names = lines[len(comments)].split(",")
    arr = np.loadtxt(path, delimiter=",", skiprows=len(comments) + 1, ndmin=2)
    return comments, names, arr


def _layout(comments):
    """What the header convention fixes: '# lrsim ...' first, '# config: {json}' among the
    comments, '# units: ...' last, right before the names line."""
    assert comments[0].startswith("# lrsim ")
    cfg = [c for c in comments if c.startswith("# config: ")]
    assert len(cfg) == 1 and isinstance(json.loads(cfg[0][len("# config: "):]), dict)
    assert comments[-1].startswith("# units: ")
    return comments[-1][len("# units: "):].split(",")


def _has_colour(png, rgb, n=50):
    import matplotlib.image as mpimg

    img = (mpimg.imread(png)[..., :3] * 255).round()
    return np.sum(np.all(np.abs(img - rgb) < 8, axis=-1)) > n


def test_fig1_csv_is_the_target_with_the_papers_numbers(tmp_path, cfg, capsys):
    assert main(["reproduce", "fig1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "34.56 kt" in out and "121.92 m" in out
    comments, names, arr = _read(tmp_path / "fig1.csv")
    assert names == ["t", "f_t", "f_t_dot", "f_t_ddot"]
    assert _layout(comments) == ["s", "m", "m/s", "m/s^2"]
    # the same layout as an export of a run file
    exp = tmp_path / "run.csv"
    assert main(["export", str(OLD_RUN), "--to", "csv", "--out", str(exp)]) == 0
    ec, en, _ = _read(exp)
    units = _layout(ec)
    assert en[:1] == ["t"] and len(units) == len(en) and units[:2] == ["s", "s"]
    t = arr[:, 0]
    assert len(t) == 6000 and np.array_equal(t, np.arange(6000) * cfg.timing.dt)
    want = target(t, cfg)
    for i in range(3):
        assert np.array_equal(arr[:, 1 + i], want[i])  # %.17g: float64 round-trips
    peak_v = np.max(np.abs(arr[:, 2]))
    assert peak_v == pytest.approx(2.1875 * 121.92 / 15.0, rel=1e-12)
    assert round(peak_v / KNOT, 1) == 34.6
    assert np.max(arr[:, 1]) == pytest.approx(121.92, abs=1e-9)
    still = (t < 10) | ((t > 25) & (t < 35)) | (t > 50)
    assert np.all(arr[still, 2] == 0.0) and np.all(arr[still, 3] == 0.0)
    png = tmp_path / "fig1.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _has_colour(png, (31, 119, 180)) and _has_colour(png, (44, 160, 44))  # C0, green


def test_fig12_csv_is_the_disturbance_with_the_papers_std(tmp_path, cfg, capsys):
    assert main(["reproduce", "fig12", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "3.9943 deg" in out
    comments, names, arr = _read(tmp_path / "fig12.csv")
    assert names == ["t", "f_d"] and _layout(comments) == ["s", "deg"]
    t, f_d = arr[:, 0], arr[:, 1]
    assert np.array_equal(f_d, np.degrees(disturbance(t, cfg)))
    period = f_d[500:6000]  # the measurement window: one period, T_m = 55 s
    d = cfg.disturbance
    closed = 4.0 * math.sqrt(sum(a * a for a in d.amplitudes) / 2.0)
    assert np.std(period) == pytest.approx(closed, rel=1e-9)
    assert round(float(np.std(period)), 3) == 3.994
    assert _has_colour(tmp_path / "fig12.png", (214, 39, 40))  # the spectral lines


def test_fig12_spectrum_has_the_eleven_lines(cfg):
    from app.commands.reproduce_fig12 import compute

    res = compute(cfg)
    p, w = res["power"], res["omega"]
    d = cfg.disturbance
    lines = np.flatnonzero(p > 1e-9 * p.max())
    assert list(lines) == list(d.harmonics)  # bin n is harmonic n of 2 pi / T_m
    assert np.allclose(w[lines], res["harmonics_rad_s"], rtol=1e-12)
    assert np.allclose(p[lines], [(4.0 * a) ** 2 / 2.0 for a in d.amplitudes], rtol=1e-9)
    assert p.sum() == pytest.approx(res["std_window_deg"] ** 2, rel=1e-9)


def test_reproduce_all_writes_every_figure_and_an_index(tmp_path, capsys):
    assert main(["reproduce", "all", "--out", str(tmp_path), "--runs", "2"]) == 0
    capsys.readouterr()
    index = (tmp_path / "index.md").read_text(encoding="utf-8")
    listed = re.findall(r"\]\(([^)]+)\)", index)
    for stem in ("fig1", "fig6", "fig8", "fig9", "fig12"):
        assert f"{stem}.png" in listed and any(f.startswith(stem) and f.endswith(".csv")
                                               for f in listed), stem
    from sessions.outputs import MANIFEST  # lrsim's record of what it wrote there

    assert sorted(listed) == sorted(p.name for p in tmp_path.iterdir()
                                    if p.name not in ("index.md", MANIFEST))
    assert "34.6 kt" in index and "std over one period 3.994 deg" in index
    assert "RLFF: ARX(5,5)" in index and "lrsim reproduce fig9 --out DIR --runs 2" in index
    rows = (tmp_path / "fig9_vaf.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 * 2
