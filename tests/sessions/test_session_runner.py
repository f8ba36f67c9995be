"""Sessions: folder layout, the sidecar, the protocol file, and the runner flying real runs
(the loop, a model pilot, the Recorder) through training, the plateau and measurement."""

from __future__ import annotations

import pytest
import yaml

from app.clock import SimClock
from app.config import ConfigError
from app.errors import UsageError
from app.loop import run
from pilot_models.model_pilot import ModelPilot
from sessions.recorder import Recorder
from sessions.runfile import read_run
from sessions.session import (
    Condition,
    Measurement,
    Protocol,
    SessionRunner,
    Training,
    check_subject,
    load_protocol,
)


def fly(plan, path):
    """The headless stand-in for the lab window: same loop, model pilot, recorder."""
    assert plan.condition.input == "model"
    return run(plan.config, SimClock(), ModelPilot(plan.config), [Recorder(path, plan.meta)],
               seed=plan.seed, duration_s=6.0)


MODEL = (Condition(name="fb2", input="model", pilot="FB", disturbance_gain=2.0),
         Condition(name="rlff4", input="model", pilot="RLFF", disturbance_gain=4.0))


def test_plateau_then_measurement(tmp_path):
    proto = Protocol(conditions=MODEL,
                     training=Training(rule="plateau", runs=3, window=3, tolerance=0.5,
                                       condition="rlff4"),
                     measurement=Measurement(runs=2))
    r = SessionRunner(tmp_path, "S07", protocol=proto)
    asked = []
    done = r.run_session(fly, confirm_plateau=lambda st: asked.append(st) or True)
    assert [e["kind"] for e in done] == ["training"] * 3 + ["measurement"] * 4
    assert [e["condition"] for e in done[3:]] == ["fb2", "fb2", "rlff4", "rlff4"]
    assert len(asked) == 1 and asked[0].reached and len(asked[0].window) == 3
    assert r.status == "finished" and r.next_plan() is None
    ses = tmp_path / "sub-S07" / "ses-01"
    side = yaml.safe_load((ses / "session.yaml").read_text())
    assert side["subject"] == "S07" and side["plateau"]["confirmed"] is True
    assert [x["run"] for x in side["runs"]] == list(range(1, 8))
    for e in side["runs"]:
        f = ses / f"sub-S07_ses-01_run-{e['run']:03d}.lrrun"
        d = read_run(f)
        assert d.complete and e["file"] == f.name
        assert d.run["kind"] == e["kind"] and d.run["subject"] == "S07" and d.run["run"] == e["run"]
        assert d.metrics()["rms_ey_m"] == pytest.approx(e["rms_ey_m"], rel=1e-12)
    gains = {e["condition"]: read_run(ses / e["file"]).config.disturbance.gain
             for e in side["runs"]}
    assert gains == {"fb2": 2.0, "rlff4": 4.0}
    assert not list(ses.glob(".*tmp*"))  # atomic writes leave no temp files
    # a finished session: the same command starts session 2
    assert SessionRunner(tmp_path, "S07").session == 2


def test_no_plateau_asks_at_max_and_repeat_abort(tmp_path):
    proto = Protocol(conditions=MODEL[:1],
                     training=Training(rule="plateau", runs=2, window=2, tolerance=1e-9,
                                       max_runs=3),
                     measurement=Measurement(runs=1))
    r = SessionRunner(tmp_path, "P3", protocol=proto)
    for _ in range(3):
        plan = r.next_plan()
        assert plan.kind == "training" and not plan.plateau_pending
        r.fly_next(fly)
    st = r.plateau()
    assert not st.reached and st.at_max and r.next_plan().plateau_pending
    r.confirm_plateau()  # the experimenter decides training is enough
    plan, entry = r.fly_next(fly)
    assert plan.kind == "measurement" and plan.number == 4
    r.repeat_last()
    plan = r.next_plan()
    assert plan.kind == "measurement" and plan.number == 5  # new number; file 4 stays
    assert (r.dir / "sub-P3_ses-01_run-004.lrrun").exists()
    r.abort_session("subject felt unwell")
    assert r.next_plan() is None
    assert SessionRunner(tmp_path, "P3").session == 2


def test_fixed_training_and_resume_after_a_crash(tmp_path):
    proto = Protocol(conditions=MODEL[:1], training=Training(rule="fixed", runs=2),
                     measurement=Measurement(runs=1))
    r = SessionRunner(tmp_path, "A1", protocol=proto)
    r.fly_next(fly)

    def crash(plan, path):
        class Boom(ModelPilot):
            def read(self, frame):
                if frame[0] >= 2.0:
                    raise RuntimeError("power cut")
                return super().read(frame)

        return run(plan.config, SimClock(), Boom(plan.config), [Recorder(path, plan.meta)],
                   duration_s=6.0)

    with pytest.raises(RuntimeError):
        r.fly_next(crash)
    assert r.runs[-1]["complete"] is False and "power cut" in r.runs[-1]["reason"]
    # the sidecar forgets run 2 (the program died before writing it) and run 2 is torn
    side = r.sidecar
    tree = yaml.safe_load(side.read_text())
    tree["runs"] = tree["runs"][:1]
    side.write_text(yaml.safe_dump(tree))
    f2 = r.run_path(2)
    f2.write_bytes(f2.read_bytes()[:-500])
    again = SessionRunner(tmp_path, "A1")  # same command, no --protocol: resumes
    assert again.session == 1 and again.recovered == [2]
    assert again.runs[1]["complete"] is False and again.runs[1]["kind"] == "training"
    plan = again.next_plan()
    assert plan.number == 3 and plan.kind == "training"  # the aborted run does not count
    again.fly_next(fly)
    assert again.next_plan().kind == "measurement"
    with pytest.raises(UsageError, match="another protocol"):
        SessionRunner(tmp_path, "A1", protocol=Protocol())


def test_subject_ids_are_pseudonymous():
    assert check_subject("S07") == "S07"
    for bad in ("John Smith", "jane.doe", "", "x" * 17, "../etc", "Müller"):
        with pytest.raises(UsageError, match="pseudonymous"):
            check_subject(bad)


def test_protocol_file_errors_name_file_and_line(tmp_path):
    p = tmp_path / "proto.yaml"
    p.write_text(
        "name: pilot-study\n"
        "conditions:\n"
        "  - {name: js, input: joystick, disturbance_gain: 4}\n"
        "  - {name: kb, input: keyboard, scene: schematic}\n"
        "training: {rule: plateau, window: 4, tolerance: 0.05}\n"
        "measurement: {runs: 10}\n"
    )
    proto = load_protocol(p)
    assert [c.name for c in proto.conditions] == ["js", "kb"]
    assert proto.conditions[1].scene == "schematic" and proto.training.window == 4
    cases = {
        "training:\n  rule: sometimes\n": f"{p}:2: training.rule: 'sometimes' is not one of",
        "measurement:\n  runs: 0\n": f"{p}:2: measurement.runs: 0 is out of range",
        "conditions:\n  - name: a\n    inptu: joystick\n": f"{p}:3: unknown key",
        "training:\n  tolerance: 0\n": f"{p}:2: training.tolerance",
        "conditions:\n  - {name: a}\n  - {name: a}\n": "duplicate name 'a'",
        "training: {condition: nope}\n": "training.condition: 'nope' is not one of",
        "conditions: [}\n": f"{p}:1: malformed YAML",
    }
    for text, msg in cases.items():
        p.write_text(text)
        with pytest.raises(ConfigError) as e:
            load_protocol(p)
        assert msg in str(e.value), (text, str(e.value))
    with pytest.raises(ConfigError, match="no such protocol file"):
        load_protocol(tmp_path / "missing.yaml")


def test_seed_base_gives_a_simulated_subject_its_own_seeds(tmp_path):
    proto = Protocol(conditions=MODEL[:1], training=Training(rule="fixed", runs=1),
                     measurement=Measurement(runs=1))
    lab = SessionRunner(tmp_path, "L1", protocol=proto)
    assert lab.next_plan().seed == 1000 + 1  # a lab session: session * 1000 + run
    assert "seed_base" not in yaml.safe_load(lab.sidecar.read_text())
    r = SessionRunner(tmp_path, "S1", protocol=proto, seed_base=300_000)
    assert r.next_plan().seed == 300_000 + 1000 + 1
    r.fly_next(fly)
    assert read_run(r.run_path(1)).run["seed"] == 300_000 + 1000 + 1
    assert yaml.safe_load(r.sidecar.read_text())["seed_base"] == 300_000
    again = SessionRunner(tmp_path, "S1")  # resumed: the stored base goes on
    assert again.next_plan().seed == 300_000 + 1000 + 2
    with pytest.raises(UsageError, match="seeds start at 300000, not 7"):
        SessionRunner(tmp_path, "S1", seed_base=7)
