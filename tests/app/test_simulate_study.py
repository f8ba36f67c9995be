"""``lrsim simulate-study`` then ``lrsim analyze DATA``: four simulated subjects (FB, LFF,
RLFF, RLFF) written as real session folders, and the whole-study analysis of them. The study
is kept small for CI (a protocol with a 3-run plateau window and 4 measurement runs); the
full-size study (default protocol, 10 measurement runs) is in the README."""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest
import yaml

from app.cli import main
from app.commands.simulate_study import NOVICE_K_E_Y, NOVICE_REMNANT, TAU_RUNS
from sessions.runfile import read_run
from sessions.session import read_sidecar

SETS = ("FB", "LFF", "RLFF", "RLFF")
PROTOCOL = {"training": {"rule": "plateau", "runs": 3, "window": 3, "tolerance": 0.15,
                         "max_runs": 12},
            "measurement": {"runs": 4}}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    proto = root / "protocol.yaml"
    proto.write_text(yaml.safe_dump(PROTOCOL))
    data = root / "DATA"
    assert main(["simulate-study", "--data", str(data), "--subjects", ",".join(SETS),
                 "--protocol", str(proto)]) == 0
    return data


@pytest.fixture(scope="module")
def analysis(study):
    out = study.parent / "OUT"
    assert main(["analyze", str(study), "--out", str(out)]) == 0
    return study, out, json.loads((out / "analysis.json").read_text())


def _session(data, i):
    return data / f"sub-S{i + 1:02d}" / "ses-01"


def _runs(folder):
    return sorted(folder.glob("*.lrrun"))


def _plateau(rms, tr) -> bool:
    """The protocol's rule after these training runs: the last ``window`` RMS(e_y) within
    ``tolerance`` of their mean, at least ``runs`` runs."""
    win = rms[-tr["window"]:]
    mean = sum(win) / len(win)
    return len(rms) >= tr["runs"] and max(abs(v - mean) for v in win) / mean <= tr["tolerance"]


def test_one_finished_session_per_subject_trained_by_the_protocols_rule(study):
    data = study
    tr = PROTOCOL["training"]
    assert sorted(p.name for p in data.iterdir()) == ["sub-S01", "sub-S02", "sub-S03",
                                                      "sub-S04"]
    for i, name in enumerate(SETS):
        ses = _session(data, i)
        side = read_sidecar(ses)
        assert side["status"] == "finished" and side["subject"] == f"S{i + 1:02d}"
        assert side["protocol"]["conditions"][0]["pilot"] == name
        assert side["protocol"]["conditions"][0]["input"] == "model"
        assert (ses / "learning_curve.png").stat().st_size > 10000
        kinds = [r["kind"] for r in side["runs"]]
        n_train = kinds.count("training")
        assert kinds == ["training"] * n_train + ["measurement"] * 4
        # training stopped at the first count where the plateau rule holds (or at max_runs):
        # the rule recomputed from the run files themselves
        rms = [read_run(p).metrics()["rms_ey_m"] for p in _runs(ses)[:n_train]]

        stops = [k for k in range(tr["window"], n_train + 1) if _plateau(rms[:k], tr)]
        assert (stops and stops[0] == n_train) or (not stops and n_train == tr["max_runs"])
        assert side["plateau"]["confirmed"] is True


def test_training_moves_from_the_novice_to_the_subjects_set(study, cfg):
    data = study
    ses = _session(data, 1)  # LFF
    files = _runs(ses)
    side = read_sidecar(ses)
    train = [files[k] for k, r in enumerate(side["runs"]) if r["kind"] == "training"]
    for n, f in enumerate(train, 1):
        d = read_run(f)
        p = 1.0 - math.exp(-(n - 1) / TAU_RUNS)
        name = f"LFF-t{n:02d}"
        assert d.run["pilot"] == name and d.run["kind"] == "training"
        c = d.config
        assert c.pilot.model == name
        assert c.pilot.sets[name].K_t_y == pytest.approx(p, abs=1e-12)
        assert c.pilot.sets[name].K_t_phi == 0.0
        assert c.pilot.K_e_y == pytest.approx((NOVICE_K_E_Y + (1 - NOVICE_K_E_Y) * p) * 0.15)
        assert c.remnant.intensity == pytest.approx(
            (1 + (NOVICE_REMNANT - 1) * (1 - p)) * cfg.remnant.intensity)
        assert d.run["simulated"]["progress"] == pytest.approx(p)
        assert c.pilot.sets["LFF"].K_t_y == 1.0  # the table's sets are still there
    meas = [files[k] for k, r in enumerate(side["runs"]) if r["kind"] == "measurement"]
    for f in meas:
        d = read_run(f)
        assert d.run["pilot"] == "LFF" and d.run["remnant"] is True
        assert d.config.pilot.K_e_y == cfg.pilot.K_e_y
        assert d.config.remnant.intensity == cfg.remnant.intensity
        assert set(d.config.pilot.sets) == set(cfg.pilot.sets)
    first = read_run(train[0]).metrics()["rms_ey_m"]
    final = np.mean([read_run(f).metrics()["rms_ey_m"] for f in meas])
    assert first > 3.0 * final  # the novice (pure feedback, half K_e_y) is far worse


def test_every_subject_has_its_own_seeds(study):
    data = study
    us = []
    for i in (2, 3):  # the two RLFF subjects
        for f in _runs(_session(data, i)):
            d = read_run(f)
            assert d.run["seed"] == (i + 1) * 100_000 + 1000 + d.run["run"]
        us.append(read_run(_runs(_session(data, i))[-1]).channels["u"])
    assert not np.array_equal(us[0], us[1])


def test_runs_verify_summarise_and_export(study, tmp_path, capsys):
    data = study
    first_training = _runs(_session(data, 1))[0]
    last_measurement = _runs(_session(data, 3))[-1]
    for f in (first_training, last_measurement):
        assert main(["replay", str(f), "--verify"]) == 0
    assert main(["summary", str(_session(data, 0))]) == 0
    out = capsys.readouterr().out
    assert "measurement" in out and "training" in out
    assert main(["export", str(last_measurement), "--to", "csv",
                 "--out", str(tmp_path / "r.csv")]) == 0
    assert (tmp_path / "r.csv").stat().st_size > 100000


def test_analyze_pools_the_study_and_finds_each_subjects_set(analysis, cfg):
    data, out, res = analysis
    assert res["subject_ids"] == ["S01", "S02", "S03", "S04"]
    assert res["conditions"] == ["model"]
    assert len(res["measurement_runs"]) == 16 and res["left_out"] == []
    o = res["order"]
    assert isinstance(o["chosen"]["na"], int) and isinstance(o["chosen"]["nb"], int)
    assert o["rule"] == "plateau" and len(o["table"]["vaf"]) == 16  # all 16 runs pooled
    assert {"paper", "plateau", "bic"} <= set(o)
    for (sid, v), name in zip(res["subjects"].items(), SETS):
        assert len(v["measurement_runs"]) == 4
        assert v["nearest_model"] == name, (sid, v["distances"])
        assert v["input"] == [f"model {name}"]
        d = v["distances"]["pooled_order" if v["decided_with"] == "pooled order"
                           else "own_order"]
        assert v["nearest_distance_db"] == min(x["d_db"] for x in d.values())
        # best max|e_y| is that of the files: the smallest over all the subject's runs
        files = _runs(_session(data, int(sid[1:]) - 1))
        best = min(np.max(np.abs(read_run(f).channels["e_y"][500:])) for f in files)
        assert v["best_max_ey_m"] == pytest.approx(best, rel=1e-12)
        assert 50.0 < v["mean_vaf_pct"] < 100.0
    # Fig. 6 at the study's disturbance, from the batch kernel
    from pilot_models.batch import metrics, simulate

    f6 = res["fig6"]
    assert f6["disturbance_gain_deg"] == 4.0
    for m in ("FB", "RLFF"):
        want = metrics(simulate(cfg, m, remnant=False, gain=4.0), cfg)["max_ey_m"]
        assert f6["max_ey_m"][m] == pytest.approx(want, rel=1e-12)
    assert 2.9 < f6["max_ey_m"]["FB"] < 3.1 and 0.25 < f6["max_ey_m"]["RLFF"] < 0.3
    s = res["subjects"]
    assert "FB" in s["S03"]["fig6_better_than"] and "LFF" in s["S03"]["fig6_better_than"]
    assert "RLFF" in s["S02"]["fig6_worse_than"]


def test_study_csv_has_one_row_per_run(analysis):
    data, out, res = analysis
    with (out / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    files = sorted(data.glob("sub-*/ses-*/*.lrrun"))
    assert len(rows) == len(files) == len(res["runs"])
    assert [r["name"] for r in rows] == [f.name for f in files]
    for r in rows:
        m = re.fullmatch(r"sub-(S\d\d)_ses-(\d\d)_run-(\d{3})\.lrrun", r["name"])
        assert (r["subject"], int(r["session"]), int(r["run"])) == (
            m.group(1), int(m.group(2)), int(m.group(3)))
        assert r["condition"] == "model" and r["verdict"] == "ok"  # the loop's verdict
        assert (r["vaf_pct"] != "") == (r["kind"] == "measurement")
    with (out / "subjects.csv").open() as fh:
        subj = list(csv.DictReader(fh))
    assert [r["nearest_model"] for r in subj] == list(SETS)
    page = (out / "report.html").read_text()
    # Figs. 13-18 and the pilot-model fit's K_t figure
    assert len(re.findall(r'src="data:image/png;base64,', page)) == 7
    assert "http://" not in page and "https://" not in page


def test_analyze_fits_the_pilot_model_per_subject(analysis):
    """The per-subject table (pooled over the measurement runs) holds fit_subject's numbers
    for the subject's session folder, pilot_fit.csv every run's too, and the K_t figure
    draws each subject at its pooled value."""
    from sessions.fitting import fit_subject
    from sessions.report import FIT_COLUMNS, make_figures

    data, out, res = analysis
    pf = res["pilot_fit"]
    assert pf["method"] == "pem" and pf["workers"] == 2 and pf["seconds"] > 0
    print(f"pilot-model fits of the study: {pf['seconds']:.1f} s")
    assert pf["fits"] == 16 + 4  # every measurement run and each subject's pool
    subs = pf["conditions"][0]["subjects"]
    assert list(subs) == ["S01", "S02", "S03", "S04"]
    for sid in subs:
        assert len(subs[sid]["runs"]) == 4 and subs[sid]["pooled"]["converged"]
    own = fit_subject(_session(data, 2), workers=2)  # S03, the LFF subject
    mine = subs["S03"]
    assert own["subject"] == "S03"
    assert mine["pooled"]["params"] == own["pooled"]["params"]
    assert mine["pooled"]["stderr"] == own["pooled"]["stderr"]
    assert mine["pooled"]["vaf"] == own["pooled"]["vaf"]
    assert [r["params"] for r in mine["runs"]] == [r["params"] for r in own["runs"]]
    p, se = own["pooled"]["params"], own["pooled"]["stderr"]
    assert p["K_t_y"] == pytest.approx(1.0, abs=0.1)  # the LFF set
    # the HTML table shows them, value ± stderr, with the VAF and the method
    page = (out / "report.html").read_text()
    table = page[page.index("id='pilot_fit_table'"):]
    table = table[: table.index("</table>")]
    row = table[table.index("<td class=\"l\">S03</td>"):]
    row = row[: row.index("</tr>")]
    cells = re.findall(r"<td[^>]*>([^<]*)</td>", row)
    assert cells[:4] == ["S03", "4", "pem", f"{own['pooled']['vaf']:.1f}"]
    assert cells[4:] == [f"{p[k]:.3f} ± {se[k]:.3f}" for k in FIT_COLUMNS]
    assert '<figure id="pilot_fit">' in page
    # pilot_fit.csv: the pool and each run of each subject, the same numbers
    with (out / "pilot_fit.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 * 5
    pooled = [r for r in rows if r["subject"] == "S03" and r["fit"] == "pooled"]
    assert len(pooled) == 1 and pooled[0]["n_runs"] == "4" and pooled[0]["converged"] == "True"
    for k in FIT_COLUMNS:
        assert float(pooled[0][k]) == p[k] and float(pooled[0][f"{k}_stderr"]) == se[k]
    # the figure: every subject on the axis, the pooled estimate drawn at its value
    fig = make_figures(res)["pilot_fit"]
    ax_y, ax_phi = fig.get_axes()
    assert [t.get_text() for t in ax_y.get_xticklabels()] == ["S01", "S02", "S03", "S04"]
    for ax, key in ((ax_y, "K_t_y"), (ax_phi, "K_t_phi")):
        ys = [ln.get_ydata()[0] for ln in ax.get_lines()
              if ln.get_color() == "C3" and ln.get_marker() == "o"]
        assert ys == pytest.approx([subs[s]["pooled"]["params"][key] for s in subs])


def test_analyze_no_fit_leaves_the_fits_out(study, tmp_path, capsys):
    out = tmp_path / "O"
    assert main(["analyze", str(study), "--out", str(out), "--no-fit", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert "pilot_fit" not in summary
    assert "pilot_fit" not in json.loads((out / "analysis.json").read_text())
    assert not (out / "pilot_fit.csv").exists()
    page = (out / "report.html").read_text()
    assert "pilot_fit" not in page and len(re.findall(r"data:image/png", page)) == 6
    assert main(["analyze", str(study), "--out", str(out), "--fit-workers", "0"]) == 2


def test_simulate_study_errors(tmp_path, capsys):
    assert main(["simulate-study", "--data", str(tmp_path / "D"), "--subjects",
                 "FB,NOPE"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'NOPE' is not one of FB, RFF, LFF, RLFF" in err
    assert not (tmp_path / "D").exists()
    assert main(["simulate-study", "--data", str(tmp_path / "D"), "--subjects", "FB,,LFF"]) == 2
    assert main(["simulate-study", "--data", str(tmp_path / "D"), "--subjects", "FB",
                 "--seed", "-1"]) == 2


def test_a_set_from_the_config_and_no_second_study_on_top(tmp_path, capsys):
    conf = tmp_path / "half.yaml"
    conf.write_text("pilot:\n  sets:\n    HALF: {K_t_y: 0.5, K_t_phi: 0.5}\n")
    proto = tmp_path / "p.yaml"
    proto.write_text(yaml.safe_dump({"training": {"rule": "fixed", "runs": 1},
                                     "measurement": {"runs": 1}}))
    args = ["simulate-study", "--data", str(tmp_path / "D"), "--subjects", "HALF",
            "--protocol", str(proto), "--config", str(conf), "--seed", "3"]
    assert main(args) == 0
    ses = tmp_path / "D" / "sub-S01" / "ses-01"
    train, meas = _runs(ses)
    assert read_run(train).run["pilot"] == "HALF-t01"
    assert read_run(train).config.pilot.sets["HALF-t01"].K_t_y == 0.0  # n = 1: the novice
    assert read_run(meas).run["pilot"] == "HALF"
    assert read_run(meas).run["seed"] == 3 * 100_000_000 + 100_000 + 1000 + 2
    assert main(["replay", str(train), "--verify"]) == 0
    capsys.readouterr()
    assert main(args) == 2  # finished: never pooled with a second simulation
    assert "already there" in capsys.readouterr().err
