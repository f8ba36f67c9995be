"""The analysis report: its JSON/CSV hold what the code computes from the runs, and its
figures plot exactly those numbers (checked on the figure objects, not pixels)."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from pilot_models import theory as th
from pilot_models.arx import fit_arx
from pilot_models.batch import simulate
from plant import channels as ch
from sessions.report import RunSignals, analyze_runs, make_figures, write_report


def _run(cfg, name, model, seed, kind="measurement"):
    fr = simulate(cfg, model, remnant=True, seed=seed)
    return RunSignals(name=name, t=fr[:, ch.T], u=fr[:, ch.U], f_t=fr[:, ch.F_T],
                   e_y=fr[:, ch.E_Y], start=500, kind=kind, number=seed + 1)


@pytest.fixture(scope="module")
def result(cfg, tmp_path_factory):
    runs = [_run(cfg, "train.lrrun", "FB", 0, "training")]
    runs += [_run(cfg, f"m{i}.lrrun", "LFF", i + 1) for i in range(3)]
    res = analyze_runs(runs, cfg, nk=(15, 15), orders=range(1, 6))
    out = tmp_path_factory.mktemp("report")
    paths = write_report(res, out)
    return runs, res, paths


def test_numbers_are_those_of_the_runs(result, cfg):
    runs, res, _ = result
    for r, row in zip(runs, res["runs"]):
        e = r.e_y[500:]
        assert row["rms_ey_m"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-12)
        assert row["max_ey_m"] == pytest.approx(np.max(np.abs(e)), rel=1e-12)
    assert res["measurement_runs"] == ["m0.lrrun", "m1.lrrun", "m2.lrrun"]
    na, nb = res["order"]["chosen"]["na"], res["order"]["chosen"]["nb"]
    for r, f in zip(runs[1:], res["fits"]):
        m = fit_arx(r.u, r.f_t, r.e_y, na, nb, (15, 15), start=500)
        assert f["vaf"] == pytest.approx(m.vaf, abs=1e-9)
        assert np.allclose(f["a"], m.a, atol=1e-9)
    traces = np.array([r.e_y[500:] for r in runs[1:]])
    assert np.allclose(res["fig14"]["mean"], traces.mean(axis=0))
    w = np.array(res["frf"]["w"])
    assert np.allclose(res["frf"]["theory"]["LFF"]["mag_db"],
                       th.magnitude_db(th.theory_for(cfg, w, "LFF")))


def test_figures_plot_the_json_numbers(result):
    _, res, _ = result
    figs = make_figures(res)
    assert set(figs) == {"fig13", "fig14", "fig15", "fig16", "fig17", "fig18"}
    rms = figs["fig13"].axes[0].lines[0].get_ydata()
    assert np.allclose(rms, [r["rms_ey_m"] for r in res["runs"]])
    lines14 = {ln.get_gid(): ln for ln in figs["fig14"].axes[0].lines}
    assert np.allclose(lines14["mean"].get_ydata(), res["fig14"]["mean"])
    assert np.allclose(lines14["m1.lrrun"].get_ydata(), res["fig14"]["e_y"]["m1.lrrun"])
    bars = [p.get_height() for p in figs["fig16"].axes[0].patches]
    assert np.allclose(bars, [f["vaf"] for f in res["fits"]])
    for fig in ("fig17", "fig18"):
        mag = {ln.get_gid(): ln for ln in figs[fig].axes[0].lines}
        ph = {ln.get_gid(): ln for ln in figs[fig].axes[1].lines}
        assert np.allclose(mag["mean"].get_ydata(), res["frf"]["mean"]["mag_db"])
        assert np.allclose(ph["mean"].get_ydata(), res["frf"]["mean"]["phase_deg"])
    th18 = {ln.get_gid(): ln for ln in figs["fig18"].axes[0].lines}
    assert np.allclose(th18["RLFF"].get_ydata(), res["frf"]["theory"]["RLFF"]["mag_db"])
    path = res["order"]["paper"]["path"]
    (mean15,) = [ln.get_ydata() for ln in figs["fig15"].axes[0].lines if ln.get_gid() == "mean"]
    assert np.allclose(mean15, np.clip([s["mean_vaf"] for s in path], -50, 100))


def test_files_are_self_contained_and_agree(result):
    _, res, paths = result
    page = paths["html"].read_text()
    assert len(re.findall(r'src="data:image/png;base64,', page)) == 6
    assert "http://" not in page and "https://" not in page
    saved = json.loads(paths["json"].read_text())
    assert saved["fits"][0]["vaf"] == pytest.approx(res["fits"][0]["vaf"])
    with paths["runs_csv"].open() as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["rms_ey_m"]) for r in rows] == pytest.approx(
        [r["rms_ey_m"] for r in res["runs"]])
    assert rows[0]["vaf_pct"] == "" and float(rows[1]["vaf_pct"]) == pytest.approx(
        res["fits"][0]["vaf"])
    with paths["ey_csv"].open() as fh:
        data = list(csv.reader(fh))
    assert data[0] == ["t_s", "m0.lrrun", "m1.lrrun", "m2.lrrun", "mean"]
    assert float(data[1][-1]) == pytest.approx(res["fig14"]["mean"][0])
