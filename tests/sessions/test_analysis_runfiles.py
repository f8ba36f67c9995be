"""identify and analyze on real run files: runs flown by the loop with the sessions Recorder,
read back through the sessions reader (a torn one too)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from app.cli import main
from app.clock import SimClock
from app.loop import run
from pilot_models.arx import fit_arx
from pilot_models.model_pilot import ModelPilot
from sessions.recorder import Recorder
from sessions.runfile import read_run


@pytest.fixture(scope="module")
def folder(cfg, tmp_path_factory):
    d = tmp_path_factory.mktemp("ses")
    for i in range(1, 5):
        run(cfg, SimClock(cfg.timing.rate_hz), ModelPilot(cfg, model="LFF"),
            [Recorder(d / f"run-{i:03d}.lrrun")], seed=i)
    torn = d / "run-004.lrrun"
    data = torn.read_bytes()
    torn.write_bytes(data[: len(data) // 2])  # killed mid-run: no footer, half the blocks
    (d / "session.yaml").write_text(yaml.safe_dump({"runs": [
        {"run": 1, "file": "run-001.lrrun", "kind": "training"},
        {"run": 2, "file": "run-002.lrrun", "kind": "measurement"},
        {"run": 3, "file": "run-003.lrrun", "kind": "measurement"},
        {"run": 4, "file": "run-004.lrrun", "kind": "measurement"},
    ]}))
    return d


def test_identify_json_matches_the_file_arrays(folder, capsys):
    f = folder / "run-002.lrrun"
    assert main(["identify", str(f), "--nk", "15,15", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    (row,) = res["runs"]
    c = read_run(f).channels
    m = fit_arx(c["u"], c["f_t"], c["e_y"], 4, 3, (15, 15), start=500)
    assert row["vaf"] == pytest.approx(m.vaf, abs=1e-9) and 80.0 < row["vaf"] < 99.0
    assert np.allclose(row["a"], m.a) and row["stable"] is True
    assert (row["na"], row["nb"], row["nk_ft"], row["nk_ey"]) == (4, 3, 15, 15)
    # the table form, and the delay rule when --nk is not given
    assert main(["identify", str(f), str(folder / "run-004.lrrun")]) == 0
    out = capsys.readouterr().out
    assert "run-002.lrrun" in out and "incomplete run" in out


def test_analyze_uses_session_kinds(folder, tmp_path):
    out = tmp_path / "rep"
    assert main(["analyze", str(folder), "--out", str(out), "--nk", "15,15",
                 "--max-order", "4", "--no-fit"]) == 0
    res = json.loads((out / "analysis.json").read_text())
    assert res["measurement_runs"] == ["run-002.lrrun", "run-003.lrrun"]  # torn one left out
    assert [r["kind"] for r in res["runs"]][:3] == ["training", "measurement", "measurement"]
    c = read_run(folder / "run-003.lrrun").channels
    e = c["e_y"][500:]
    assert res["runs"][2]["rms_ey_m"] == pytest.approx(np.sqrt(np.mean(e * e)), rel=1e-12)
    assert (out / "report.html").stat().st_size > 10000
