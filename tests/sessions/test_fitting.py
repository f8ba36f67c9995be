"""The pilot-model fit over run files and sessions (sessions.fitting): a recorded run read
for the fit is the run, a subject's measurement runs pooled, the feedforward figure, the
refusals, and ``lrsim fit`` itself (JSON, text, exit 2 on bad input)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from app.cli import main
from pilot_models import fit as F
from pilot_models.batch import simulate
from plant import channels as ch
from plant.errors import UsageError
from sessions import fitting as SF


def record_model_run(cfg, path, *, seed=3, duration_s=8.0, model=None):
    """A model-pilot run flown through the loop with a Recorder (as conftest's)."""
    from app.clock import SimClock
    from app.loop import run
    from pilot_models.model_pilot import ModelPilot
    from sessions.recorder import Recorder

    cfg = cfg.replace(**{"timing.block_s": 0.5})
    return run(cfg, SimClock(cfg.timing.rate_hz), ModelPilot(cfg, model=model),
               [Recorder(path, None)], seed=seed, duration_s=duration_s)


@pytest.fixture(scope="module")
def runs20(tmp_path_factory, cfg):
    """Two 20 s runs with remnant (LFF seed 1, RLFF seed 2), recorded by the loop."""
    d = tmp_path_factory.mktemp("fit")
    out = []
    for model, seed in (("LFF", 1), ("RLFF", 2)):
        p = d / f"{model}.lrrun"
        record_model_run(cfg, p, seed=seed, duration_s=20.0, model=model)
        out.append(p)
    return out


def test_a_recorded_run_reads_as_the_batch_run(cfg, runs20):
    """load_fit_run: the frames are the batch kernel's (same seed), the window starts at
    5 s, the config is the header's."""
    r = SF.load_fit_run(runs20[0])
    fr = simulate(cfg, "LFF", remnant=True, seed=1, duration_s=20.0)
    for c in (ch.U, ch.PHI, ch.E_Y, ch.F_T_DDDOT, ch.Y_DDOT, ch.STICK):
        np.testing.assert_array_equal(r.frames[:, c], fr[:, c])
    assert r.start == 500 and r.n == 2000 and r.dt == 0.01


def test_fit_files_rows_and_pooled(runs20):
    res = SF.fit_files(runs20, na=3, nb=3)
    assert [row["file"] for row in res["runs"]] == [str(p) for p in runs20]
    assert res["pooled"]["n_runs"] == 2 and res["pooled"]["converged"]
    for row in res["runs"] + [res["pooled"]]:
        assert set(row["params"]) == set(F.NAMES) and set(row["stderr"]) == set(F.NAMES)
        assert row["params"]["K_t_y"] == pytest.approx(1.0, abs=0.15)
        fr = row["frequency"]
        assert len(fr["w"]) == len(fr["model"]["mag_db"]) == len(fr["arx"]["mag_db"])
        assert np.isfinite(fr["mismatch_db"]) and np.isfinite(fr["mismatch_deg"])


def test_two_workers_give_the_same_rows(runs20):
    one = SF.fit_files(runs20, workers=1, pooled=False)
    two = SF.fit_files(runs20, workers=2, pooled=False)
    for a, b in zip(one["runs"], two["runs"]):
        assert a["params"] == b["params"] and a["stderr"] == b["stderr"]


def _session(tmp_path, cfg, runs):
    """A session folder: sub-S01/ses-01 with runs (model, seed, kind, duration)."""
    d = tmp_path / "sub-S01" / "ses-01"
    d.mkdir(parents=True)
    entries = []
    for i, (model, seed, kind, dur) in enumerate(runs, 1):
        name = f"sub-S01_ses-01_run-{i:03d}.lrrun"
        record_model_run(cfg, d / name, seed=seed, duration_s=dur, model=model)
        entries.append({"run": i, "file": name, "kind": kind})
    (d / "session.yaml").write_text(yaml.safe_dump({"subject": "S01", "runs": entries}))
    return d


def test_fit_subject_pools_the_measurement_runs(tmp_path, cfg):
    """Training runs are left out, a too-short measurement run is skipped with its reason,
    the others are fitted and pooled; the figure draws the subject."""
    d = _session(tmp_path, cfg, [("FB", 9, "training", 20.0), ("RLFF", 3, "measurement", 20.0),
                                 ("RLFF", 4, "measurement", 20.0),
                                 ("RLFF", 5, "measurement", 12.0)])
    res = SF.fit_subject(d)
    assert res["subject"] == "S01"
    assert [r["file"].rsplit("/", 1)[-1] for r in res["runs"]] == [
        "sub-S01_ses-01_run-002.lrrun", "sub-S01_ses-01_run-003.lrrun"]
    assert len(res["skipped"]) == 1 and "too short" in res["skipped"][0]["reason"]
    p = res["pooled"]
    assert p["converged"] and p["n_runs"] == 2
    assert p["params"]["K_t_y"] == pytest.approx(1.0, abs=0.1)
    assert p["stderr"]["K_t_y"] > 0
    fig = SF.feedforward_figure([res, {"subject": "S02", "runs": [], "pooled": None}])
    axes = fig.get_axes()
    assert len(axes) == 2
    assert [t.get_text() for t in axes[0].get_xticklabels()] == ["S01", "S02"]
    # the pooled estimate with its error bar is drawn at the value
    ys = [ln.get_ydata()[0] for ln in axes[0].get_lines() if ln.get_color() == "C3"]
    assert ys and ys[0] == pytest.approx(p["params"]["K_t_y"])


@pytest.mark.parametrize("items, msg", [
    (["K_x=1"], "not a parameter"),
    (["K_e_phi=abc"], "not a number"),
    (["K_e_phi"], "expected NAME=VALUE"),
    (["tau_e_phi_s=0.255"], None),  # whole ticks are checked against the run's rate
])
def test_parse_fix(items, msg):
    if msg is None:
        assert SF.parse_fix(items) == {"tau_e_phi_s": 0.255}
        return
    with pytest.raises(UsageError, match=msg):
        SF.parse_fix(items)


def test_lrsim_fit_json_and_text(runs20, capsys):
    assert main(["fit", str(runs20[1]), "--json", "--fix", "omega_nms=12"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    doc = json.loads(last)
    assert set(doc) >= {"runs", "pooled"}
    row = doc["runs"][0]
    assert set(row) >= {"file", "params", "stderr", "vaf"} and row["file"] == str(runs20[1])
    assert row["params"]["omega_nms"] == 12.0 and row["stderr"]["omega_nms"] is None
    assert set(doc["pooled"]) >= {"params", "stderr", "vaf"}
    assert main(["fit", *map(str, runs20)]) == 0
    out = capsys.readouterr().out
    assert "method pem" in out and "pooled over 2 runs" in out and "K_t_phi" in out
    assert "(grid)" in out and "Y_ft+ey vs ARX" in out


def test_lrsim_fit_bad_input_exit_2(tmp_path, runs20, capsys, cfg):
    junk = tmp_path / "junk.lrrun"
    junk.write_bytes(b"not a run")
    short = tmp_path / "short.lrrun"
    record_model_run(cfg, short, duration_s=9.0)
    cases = [
        (["fit", str(runs20[0]), "--fix", "K_x=1"], "not a parameter"),
        (["fit", str(runs20[0]), "--fix", "K_t_y=one"], "not a number"),
        (["fit", str(runs20[0]), "--fix", "tau_e_y_s=0.105"], "whole number of ticks"),
        (["fit", str(junk)], "not"),
        (["fit", str(tmp_path / "none.lrrun")], "no such run file"),
        (["fit", str(short)], "too short"),
    ]
    for argv, msg in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and msg in err, (argv, err)


def test_lrsim_fit_pinned_stick_exit_2(tmp_path, cfg, capsys, monkeypatch):
    """A run whose stick sits at its stop: refused in one line (the frames of a real
    recording, the stick and u overwritten as a saturating subject would give them)."""
    p = tmp_path / "pinned.lrrun"
    record_model_run(cfg, p, duration_s=20.0)
    real = SF.load_fit_run

    def pinned(path):
        r = real(path)
        r.frames[600:1500, ch.STICK] = -cfg.stick.max_deflection_rad
        r.frames[600:1500, ch.U] = -cfg.stick.max_deflection_rad * cfg.stick.gain
        return r

    monkeypatch.setattr(SF, "load_fit_run", pinned)
    assert main(["fit", str(p)]) == 2
    err = capsys.readouterr().err
    assert "at its stop for 60 %" in err and len(err.strip().splitlines()) == 1


def test_lrsim_fit_not_converged_exit_1(runs20, capsys, monkeypatch):
    real = F._solve

    def capped(prob, x0, n_ey, n_ephi, **kw):
        pt = real(prob, x0, n_ey, n_ephi, **kw)
        pt.status, pt.message = 0, "max_nfev"
        return pt

    monkeypatch.setattr(F, "_solve", capped)
    assert main(["fit", str(runs20[0])]) == 1
    out = capsys.readouterr().out
    assert "DID NOT CONVERGE" in out and "K_t_y" not in out


def test_fit_subject_leaves_out_the_runs_analyze_leaves_out(tmp_path, cfg):
    """A measurement run the experimenter repeated (session.yaml ``excluded``) is not in the
    subject's fit, as it is not in ``lrsim analyze``'s measurement runs."""
    d = _session(tmp_path, cfg, [("RLFF", 3, "measurement", 20.0),
                                 ("RLFF", 4, "measurement", 20.0)])
    side = yaml.safe_load((d / "session.yaml").read_text())
    side["runs"][0]["excluded"] = True
    (d / "session.yaml").write_text(yaml.safe_dump(side))
    res = SF.fit_subject(d)
    assert [r["file"].rsplit("/", 1)[-1] for r in res["runs"]] == [
        "sub-S01_ses-01_run-002.lrrun"]
    assert res["pooled"]["n_runs"] == 1


def test_lrsim_fit_warns_on_any_stop_contact(tmp_path, cfg, capsys, monkeypatch):
    """A run whose stick touches its stop for 5 ticks of its 1500 (0.33 %): fitted, and the
    text and JSON say so with the share (the frames of a real recording, 5 ticks of stick
    and u overwritten as a subject hitting the stop would give them)."""
    p = tmp_path / "touch.lrrun"
    record_model_run(cfg, p, duration_s=20.0, model="RLFF")
    real = SF.load_fit_run

    def touching(path):
        r = real(path)
        r.frames[900:905, ch.STICK] = cfg.stick.max_deflection_rad
        r.frames[900:905, ch.U] = cfg.stick.max_deflection_rad * cfg.stick.gain
        return r

    monkeypatch.setattr(SF, "load_fit_run", touching)
    assert main(["fit", str(p)]) == 0
    out = capsys.readouterr().out
    assert f"WARNING: {p}: the stick touches its stop for 0.33 % of the window (5 ticks)" \
        in out
    assert main(["fit", str(p), "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["runs"][0]
    assert row["stop_contact"] == {str(p): pytest.approx(5 / 1500)}
    assert any("touches its stop" in w for w in row["warnings"])


def _row(params, converged=True, fixed=()):
    return {"converged": converged, "params": params, "fixed": list(fixed), "warnings": []}


def test_a_pooled_estimate_outside_its_runs_is_flagged():
    """S01 of a study: pooled K_t_phi 0.58 against runs -0.12..0.17: flagged with the
    numbers; inside the range, fixed, or a failed run: not."""
    base = {k: 1.0 for k in F.NAMES}
    runs = [_row({**base, "K_t_phi": v}) for v in (-0.12, 0.05, 0.17)]
    pooled = _row({**base, "K_t_phi": 0.58})
    out = SF.outside_runs(pooled, runs)
    assert out == {"K_t_phi": "K_t_phi 0.580 (runs -0.120..0.170)"}
    assert SF.outside_runs(_row({**base, "K_t_phi": 0.1}), runs) == {}
    # just outside, within its standard error (S02 of a study: K_e_phi 2.547 against
    # runs 2.268..2.533, s.e. 0.224): not flagged; beyond it: flagged, with the s.e.
    near = dict(_row({**base, "K_t_phi": 0.2}), stderr=dict.fromkeys(F.NAMES, 0.05))
    assert SF.outside_runs(near, runs) == {}
    near["stderr"]["K_t_phi"] = 0.02
    assert SF.outside_runs(near, runs) == {"K_t_phi": "K_t_phi 0.200 ± 0.020 (runs "
                                                      "-0.120..0.170)"}
    assert SF.outside_runs(_row({**base, "K_t_phi": 0.58}, fixed=["K_t_phi"]), runs) == {}
    assert SF.outside_runs(pooled, runs[:1] + [_row(None, converged=False)]) == {}
    # _assemble puts it on the pooled row, beside the fit's own warnings
    pooled["warnings"] = ["omega_nms = 100 is at the bound"]
    res = SF._assemble([None, None, None], [(r, None) for r in runs] + [(pooled, None)],
                       "pem", {}, pooled=True)
    assert res["pooled"]["outside_runs"] == ["K_t_phi"]
    (w,) = SF.outside_warning(out, 3)
    assert w.startswith("pooled estimates outside their 3 runs' own estimates: K_t_phi "
                        "0.580 (runs -0.120..0.170): ")
    assert res["pooled"]["warnings"] == ["omega_nms = 100 is at the bound", w]
    assert SF.outside_warning({}, 3) == []
