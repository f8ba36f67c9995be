"""The whole-study analysis (sessions/report.py): the distance to Eq. 19 in closed form, runs
left out by their timing verdict (hand-edited sidecar and footer), study folders, conditions
analysed apart, subjects the pooled order does not represent, and figures that plot the
JSON's numbers per subject."""

from __future__ import annotations

import csv
import json
import math
import os

import msgpack
import numpy as np
import pytest
import yaml

from app.cli import main
from pilot_models import theory as th
from pilot_models.batch import simulate
from plant import channels as ch
from sessions.report import (
    NEPER_DB,
    RunSignals,
    analyze_runs,
    load_study,
    make_figures,
    model_distance,
    write_report,
)
from sessions.runfile import packb, read_run


def test_model_distance_in_closed_form(cfg):
    w = th.frequency_grid(0.1, 30.0, 120)
    y = th.theory_for(cfg, w, "LFF")
    d = model_distance(y * 10 ** (3.0 / 20.0), y, w)  # 3 dB everywhere
    assert d["d_db"] == pytest.approx(3.0) and d["rms_db"] == pytest.approx(3.0)
    assert d["rms_deg"] == pytest.approx(0.0, abs=1e-9)
    d = model_distance(y * np.exp(1j * (0.2 + 2 * np.pi)), y, w)  # 0.2 rad, a turn off
    assert d["rms_deg"] == pytest.approx(math.degrees(0.2))
    assert d["d_db"] == pytest.approx(NEPER_DB * 0.2) and d["rms_db"] == pytest.approx(0.0)
    both = model_distance(y * 10 ** (3.0 / 20.0) * np.exp(-0.2j), y, w)
    assert both["d_db"] == pytest.approx(math.hypot(3.0, NEPER_DB * 0.2))
    # only the band counts: an error above 6 rad/s is not seen
    off = np.where(w > 6.0, 10.0, 1.0)
    assert model_distance(y * off, y, w)["d_db"] == pytest.approx(0.0, abs=1e-9)
    assert NEPER_DB == pytest.approx(8.685889638)


def _set_footer_verdict(path, verdict: str) -> None:
    """Rewrite the footer (the last record) of a run file with timing.verdict set."""
    buf = path.read_bytes()
    up = msgpack.Unpacker(raw=False)
    up.feed(buf)
    last, offset = None, 0
    while True:
        start = up.tell()
        try:
            rec = up.unpack()
        except msgpack.OutOfData:
            break
        last, offset = rec, start
    assert last["kind"] == "footer"
    last["timing"] = {**last["timing"], "verdict": verdict}
    path.write_bytes(buf[:offset] + packb(last))


@pytest.fixture(scope="module")
def one_subject(tmp_path_factory):
    """A simulated LFF subject: 1 training run, 5 measurement runs."""
    root = tmp_path_factory.mktemp("verdict")
    proto = root / "p.yaml"
    proto.write_text(yaml.safe_dump({"training": {"rule": "fixed", "runs": 1},
                                     "measurement": {"runs": 5}}))
    data = root / "DATA"
    assert main(["simulate-study", "--data", str(data), "--subjects", "LFF",
                 "--protocol", str(proto)]) == 0
    return data


def test_runs_with_an_invalid_timing_verdict_are_left_out_and_listed(one_subject, tmp_path):
    ses = one_subject / "sub-S01" / "ses-01"
    files = sorted(ses.glob("*.lrrun"))
    side = yaml.safe_load((ses / "session.yaml").read_text())
    assert [r["verdict"] for r in side["runs"]] == ["ok"] * 6  # as the runner wrote them
    side["runs"][2]["verdict"] = "invalid"  # run 3, by the sidecar
    side["runs"][5]["excluded"] = True  # run 6, repeated by the experimenter
    (ses / "session.yaml").write_text(yaml.safe_dump(side, sort_keys=False))
    _set_footer_verdict(files[3], "invalid")  # run 4, by its footer
    _set_footer_verdict(files[4], "degraded")  # run 5: degraded still counts
    assert read_run(files[3]).complete and read_run(files[3]).footer["timing"]["verdict"] \
        == "invalid"
    runs = load_study(one_subject)
    res = analyze_runs(runs, nk=(10, 10), orders=range(1, 6))
    names = [f.name for f in files]
    assert res["measurement_runs"] == [names[1], names[4]]
    left = {x["name"]: x["reason"] for x in res["left_out"]}
    assert left == {names[2]: "timing verdict invalid", names[3]: "timing verdict invalid",
                    names[5]: "excluded by the experimenter (repeated)"}
    assert [f["name"] for f in res["fits"]] == [names[1], names[4]]
    assert res["subjects"]["S01"]["left_out"] == [names[2], names[3], names[5]]
    assert [r["verdict"] for r in res["runs"]] == ["ok", "ok", "invalid", "invalid",
                                                   "degraded", "ok"]
    # the best max|e_y| never comes from a left-out run
    ok = [1, 4, 0]
    best = min(np.max(np.abs(read_run(files[i]).channels["e_y"][500:])) for i in ok)
    assert res["subjects"]["S01"]["best_max_ey_m"] == pytest.approx(best, rel=1e-12)
    # the same through the command: the study CSV says why
    out = tmp_path / "rep"
    assert main(["analyze", str(one_subject), "--out", str(out), "--nk", "10,10",
                 "--max-order", "5", "--no-fit"]) == 0
    with (out / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["verdict"] for r in rows] == ["ok", "ok", "invalid", "invalid", "degraded", "ok"]
    assert [r["measurement"] for r in rows] == ["False", "True", "False", "False", "True",
                                                "False"]
    assert rows[5]["left_out"] == "excluded by the experimenter (repeated)"
    page = (out / "report.html").read_text()
    assert "3 run(s) left out" in page and names[3] in page
    # and the session folder, the subject folder and the study folder are the same study
    for folder in (ses, ses.parent):
        again = analyze_runs(load_study(folder), nk=(10, 10), orders=range(1, 6), fig6=False)
        assert again["measurement_runs"] == res["measurement_runs"]


def _run(cfg, name, model, seed, subject, condition="", gain=4.0, kind="measurement"):
    fr = simulate(cfg, model, remnant=True, seed=seed, gain=gain)
    return RunSignals(name=name, t=fr[:, ch.T], u=fr[:, ch.U], f_t=fr[:, ch.F_T],
                      e_y=fr[:, ch.E_Y], start=500, kind=kind, number=seed, subject=subject,
                      condition=condition, disturbance_gain=gain)


def test_conditions_are_analysed_apart(cfg, tmp_path):
    runs = [_run(cfg, f"{s}-{c}-{k}.lrrun", m, 100 * i + 10 * j + k, s, c, gain)
            for i, (s, m) in enumerate((("A", "FB"), ("B", "RLFF")))
            for j, (c, gain) in enumerate((("low", 2.0), ("high", 4.0))) for k in range(2)]
    res = analyze_runs(runs, cfg, nk=(10, 10), orders=range(1, 5))
    assert list(res["conditions"]) == ["low", "high"]
    for c, gain in (("low", 2.0), ("high", 4.0)):
        g = res["conditions"][c]
        assert g["measurement_runs"] == [r.name for r in runs if r.condition == c]
        assert list(g["subjects"]) == ["A", "B"]
        assert len(g["order"]["table"]["vaf"]) == 4  # this condition's runs only
        assert g["fig6"]["disturbance_gain_deg"] == gain
        from pilot_models.batch import metrics

        want = metrics(simulate(cfg, "FB", remnant=False, gain=gain), cfg)["max_ey_m"]
        assert g["fig6"]["max_ey_m"]["FB"] == pytest.approx(want, rel=1e-12)
    assert "order" not in res and len(res["runs"]) == 8
    paths = write_report(res, tmp_path)
    figs = make_figures(res)
    assert {"fig13", "low/fig14", "high/fig18"} <= set(figs)
    _close(figs)
    assert paths["low/ey_csv"].name == "fig14_e_y_low.csv"
    with paths["runs_csv"].open() as fh:
        rows = list(csv.DictReader(fh))
    fits = {f["name"]: f for c in ("low", "high") for f in res["conditions"][c]["fits"]}
    for r in rows:
        assert float(r["vaf_pct"]) == pytest.approx(fits[r["name"]]["vaf"])
    saved = json.loads(paths["json"].read_text())
    assert set(saved["conditions"]) == {"low", "high"}


@pytest.fixture(scope="module")
def two_subjects(cfg):
    """An FB and an RLFF subject, three measurement runs each, fitted at ARX(4, 3): RLFF's
    f_t path (~ s^3 H_nms) needs more B coefficients than that (SPEC section 9)."""
    runs = [_run(cfg, f"{s}{k}.lrrun", m, 1000 * (i + 1) + k, s)
            for i, (s, m) in enumerate((("P1", "FB"), ("P2", "RLFF"))) for k in range(3)]
    runs.insert(0, _run(cfg, "P1train.lrrun", "FB", 7, "P1", kind="training"))
    return runs, analyze_runs(runs, cfg, na=4, nb=3, orders=range(1, 7))


def test_a_subject_the_pooled_order_misses_is_said_and_decided_at_its_own_order(two_subjects,
                                                                               tmp_path):
    _, res = two_subjects
    o = res["order"]
    assert o["rule"] == "given" and o["chosen"] == {"na": 4, "nb": 3}
    rep = o["subjects"]
    assert rep["P1"]["represented"] is True
    p2 = rep["P2"]
    assert p2["represented"] is False and o["represents_all"] is False
    gap = p2["own"]["mean_vaf_pct"] - p2["pooled"]["mean_vaf_pct"]
    assert gap == pytest.approx(p2["vaf_gap_pp"]) and gap > o["far_pp"]
    assert (p2["own"]["na"], p2["own"]["nb"]) != (4, 3)
    assert "P2" in o["note"] and f"ARX({p2['own']['na']},{p2['own']['nb']})" in o["note"]
    s = res["subjects"]
    assert s["P2"]["decided_with"] == "per-subject orders"
    assert s["P1"]["nearest_model"] == "FB" and s["P2"]["nearest_model"] == "RLFF"
    # at ARX(4,3) the RLFF subject would have been taken for another set
    assert s["P2"]["nearest_model_pooled_order"] != "RLFF"
    d = s["P2"]["distances"]["own_order"]
    assert s["P2"]["nearest_distance_db"] == d["RLFF"]["d_db"] == min(
        v["d_db"] for v in d.values())
    page = write_report(res, tmp_path)["html"].read_text()
    assert "Given (--na/--nb) for all 6 measurement runs" in page
    assert "ARX(4,3) does not represent every subject: P2: mean VAF" in page


def test_figures_plot_each_subjects_numbers(two_subjects):
    runs, res = two_subjects
    figs = make_figures(res)
    rows = res["runs"]
    lines13 = {ln.get_gid(): ln for ln in figs["fig13"].axes[0].lines}
    for s in ("P1", "P2"):
        assert np.allclose(lines13[s].get_ydata(), [r["rms_ey_m"] for r in rows
                                                    if r["subject"] == s])
        meas = [r["rms_ey_m"] for r in rows if r["subject"] == s and r["measurement"]]
        assert np.allclose(lines13[f"{s} measurement"].get_ydata(), meas)
    f6 = {ln.get_gid(): ln for ln in figs["fig13"].axes[1].lines}
    assert np.allclose(f6["fig6 FB"].get_ydata(), res["fig6"]["max_ey_m"]["FB"])
    for k, s in enumerate(("P1", "P2")):  # Fig. 14: one panel per subject
        ln = {x.get_gid(): x for x in figs["fig14"].axes[k].lines}
        assert np.allclose(ln["mean"].get_ydata(), res["fig14"]["subjects"][s]["mean"])
        mag, ph = figs["fig17"].axes[2 * k], figs["fig17"].axes[2 * k + 1]
        mean = res["frf"]["subjects"][s]
        assert np.allclose({x.get_gid(): x for x in mag.lines}["mean"].get_ydata(),
                           mean["mag_db"])
        assert np.allclose({x.get_gid(): x for x in ph.lines}["mean"].get_ydata(),
                           mean["phase_deg"])
        m18 = {x.get_gid(): x for x in figs["fig18"].axes[0].lines}
        assert np.allclose(m18[f"mean:{s}"].get_ydata(), mean["mag_db"])
    bars = [p.get_height() for p in figs["fig16"].axes[0].patches]
    assert np.allclose(bars, [f["vaf"] for f in res["fits"]])
    m15 = {x.get_gid(): x for x in figs["fig15"].axes[0].lines}
    assert {"mean", "mean P1", "mean P2", "chosen", "plateau", "paper"} <= set(m15)
    _close(figs)


def _close(figs) -> None:
    import matplotlib.pyplot as plt

    for f in figs.values():
        plt.close(f)


_COUNTS = """
import ctypes, json, sys
from sessions.report import one_blas_thread

def counts():
    with open("/proc/self/maps") as fh:
        libs = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower()
                       and ln.split()[-1].startswith("/")})
    out = {}
    for path in libs:
        lib = ctypes.CDLL(path)
        for name in ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
                     "openblas_get_num_threads64_", "openblas_get_num_threads"):
            if hasattr(lib, name):
                out[path] = int(getattr(lib, name)())
                break
    return out

fresh = "scipy" not in sys.modules
with one_blas_thread():
    inside = counts()
import scipy.linalg  # the fits load it lazily: it must have been held too
print(json.dumps({"fresh": fresh, "inside": inside, "after": counts()}))
"""


def test_the_analysis_holds_openblas_to_one_thread():
    """Every OpenBLAS the process loads (numpy's, and scipy's, which the fits import only
    when they run) runs one thread inside ``one_blas_thread``, and its own count after; in a
    fresh interpreter, where scipy is not loaded yet."""
    import subprocess
    import sys

    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2"}
    out = subprocess.run([sys.executable, "-c", _COUNTS], capture_output=True, text=True,
                         check=True, env=env).stdout
    res = json.loads(out.strip().splitlines()[-1])
    if not res["after"]:
        pytest.skip("no OpenBLAS with a thread count here")
    assert res["fresh"] is True  # scipy was not loaded before the analysis
    assert set(res["inside"]) == set(res["after"])  # every copy, scipy's included, was held
    assert set(res["inside"].values()) == {1}
    assert set(res["after"].values()) == {2}  # and given its own count back
