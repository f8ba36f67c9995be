"""A pilot set defined only in a user's YAML works everywhere a built-in one does: headless,
a lab run with the model pilot, a protocol condition (and a session's run of it), the
analysis report's theory curves and Fig. 6; an unknown set is one line and exit 2."""

from __future__ import annotations

import json

import pytest

from app.cli import main
from app.config import load_config

HALF = "pilot:\n  sets:\n    HALF: {K_t_y: 0.5, K_t_phi: 0.5}\n"


@pytest.fixture()
def half(tmp_path):
    p = tmp_path / "half.yaml"
    p.write_text(HALF)
    return p


def _last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_headless_flies_a_yaml_set_exactly_as_the_batch_kernel(half, capsys):
    from pilot_models.batch import metrics, simulate

    assert main(["headless", "--pilot", "HALF", "--config", str(half), "--no-remnant",
                 "--duration", "30", "--json"]) == 0
    res = _last_json(capsys)
    assert res["pilot"] == "HALF" and res["input"]["pilot"] == "HALF"
    cfg = load_config(half)
    frames = simulate(cfg, "HALF", remnant=False, duration_s=30.0)
    assert res["max_ey_m"] == metrics(frames, cfg)["max_ey_m"]
    # half the feedforward lies between the paper's FB and RLFF
    fb = metrics(simulate(cfg, "FB", remnant=False, duration_s=30.0), cfg)["max_ey_m"]
    rlff = metrics(simulate(cfg, "RLFF", remnant=False, duration_s=30.0), cfg)["max_ey_m"]
    assert rlff < res["max_ey_m"] < fb


def test_an_unknown_set_is_one_line_and_exit_2(half, capsys):
    assert main(["headless", "--pilot", "HALF", "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--pilot HALF" in err[0] and "RLFF" in err[0]
    assert main(["run", "--input", "model", "--pilot", "NOPE", "--config", str(half),
                 "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "HALF" in err[0]


def test_lab_run_with_the_model_pilot_flies_a_yaml_set(half, tmp_path, capsys):
    cfgfile = tmp_path / "lab.yaml"
    cfgfile.write_text(HALF + "display: {width: 320, height: 180, score_seconds: 0.0}\n")
    assert main(["run", "--input", "model", "--pilot", "HALF", "--config", str(cfgfile),
                 "--duration", "1", "--json"]) == 0
    res = _last_json(capsys)
    assert res["complete"] and res["input"] == {"input": "model", "pilot": "HALF",
                                                "remnant": True, "seed": 0}


def test_a_protocol_condition_takes_a_yaml_set_and_its_session_flies_it(half, tmp_path):
    from app.runs import RunSpec, fly
    from plant.errors import ConfigError
    from sessions.runfile import read_run
    from sessions.session import SessionRunner, load_protocol

    proto = tmp_path / "p.yaml"
    proto.write_text("conditions:\n  - {name: half, input: model, pilot: HALF}\n"
                     "training: {rule: fixed, runs: 1}\nmeasurement: {runs: 1}\n")
    with pytest.raises(ConfigError, match=r"p.yaml:2: conditions\[0\].pilot: 'HALF'"):
        load_protocol(proto)  # the default config has no such set
    cfg = load_config(half)
    runner = SessionRunner(tmp_path / "DATA", "S1", protocol=load_protocol(proto, cfg),
                           config=cfg)

    def fly_plan(plan, path):
        c = plan.condition
        return fly(RunSpec(plan.config, input=c.input, pilot=c.pilot, seed=plan.seed,
                           duration_s=6.0, record=str(path), meta=plan.meta))

    _, entry = runner.fly_next(fly_plan)
    assert entry["complete"]
    run = read_run(runner.run_path(1)).run
    assert run["pilot"] == "HALF" and run["condition"] == "half" and run["subject"] == "S1"
    # resuming the session with the same config reads the stored protocol back
    again = SessionRunner(tmp_path / "DATA", "S1", config=cfg)
    assert again.protocol.conditions[0].pilot == "HALF"


def test_analyze_draws_the_theory_of_every_set_recorded_or_configured(half, tmp_path, capsys):
    folder = tmp_path / "runs"
    folder.mkdir()
    assert main(["headless", "--pilot", "HALF", "--config", str(half), "--no-remnant",
                 "--duration", "20", "--record", str(folder / "half.lrrun")]) == 0
    out = tmp_path / "report"
    assert main(["analyze", str(folder), "--out", str(out), "--na", "4", "--nb", "5",
                 "--no-fit"]) == 0
    theory = json.loads((out / "analysis.json").read_text())["frf"]["theory"]
    assert list(theory) == ["FB", "RFF", "LFF", "RLFF", "HALF"]  # HALF from the run's header
    from pilot_models import theory as th

    w = th.frequency_grid(0.1, 30.0, 120)
    want = th.magnitude_db(th.theory_for(load_config(half), w, "HALF"))
    assert theory["HALF"]["mag_db"] == pytest.approx(want.tolist(), abs=1e-9)


def test_fig6_sweeps_every_set_of_the_config(half, tmp_path, capsys):
    assert main(["reproduce", "fig6", "--out", str(tmp_path), "--config", str(half),
                 "--max", "1", "--step", "1", "--no-plot"]) == 0
    head = (tmp_path / "fig6.csv").read_text().splitlines()[0]
    assert head == "disturbance_std_deg,FB,RFF,LFF,RLFF,HALF"
