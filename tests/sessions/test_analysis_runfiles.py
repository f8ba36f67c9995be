"""identify and analyze on real run files (format v1 of docs/FORMAT.md, written here by hand
with msgpack) through the sessions reader; skipped until the reader is on this branch."""

from __future__ import annotations

import json

import msgpack
import numpy as np
import pytest
import yaml

from app.cli import main
from app.config import load_config, to_dict
from pilot_models.arx import fit_arx
from pilot_models.batch import simulate
from plant import channels as ch

pytest.importorskip("sessions.runfile")


def _write(path, frames, number, complete=True):
    cfg = load_config()
    names = ch.NAMES
    with open(path, "wb") as fh:
        fh.write(msgpack.packb({
            "kind": "header", "format": "lrsim-run", "version": 1, "rate_hz": 100.0,
            "channels": dict(ch.UNITS), "config": to_dict(cfg),
            "run": {"subject": "T01", "session": 1, "run": number, "input": "model"},
            "software": {}, "created": "2026-12-13T21:00:00Z",
        }))
        for i, k0 in enumerate(range(0, len(frames), 100)):
            blk = frames[k0:k0 + 100]
            fh.write(msgpack.packb({
                "kind": "block", "index": i, "tick0": k0, "n": len(blk),
                "data": {n: blk[:, j].astype("<f8").tobytes() for j, n in enumerate(names)},
            }))
        if complete:
            fh.write(msgpack.packb({"kind": "footer", "ticks": len(frames), "complete": True,
                                    "reason": "end", "metrics": {}, "timing": {}}))


@pytest.fixture(scope="module")
def folder(cfg, tmp_path_factory):
    d = tmp_path_factory.mktemp("ses")
    frames = [simulate(cfg, "LFF", remnant=True, seed=s) for s in range(4)]
    for i, fr in enumerate(frames[:3], 1):
        _write(d / f"run-{i:03d}.lrrun", fr, i)
    _write(d / "run-004.lrrun", frames[3][:3000], 4, complete=False)
    (d / "session.yaml").write_text(yaml.safe_dump({"runs": [
        {"file": "run-001.lrrun", "kind": "training"},
        {"file": "run-002.lrrun", "kind": "measurement"},
        {"file": "run-003.lrrun", "kind": "measurement"},
        {"file": "run-004.lrrun", "kind": "measurement"},
    ]}))
    return d, frames


def test_identify_json_matches_the_arrays(folder, capsys):
    d, frames = folder
    assert main(["identify", str(d / "run-002.lrrun"), "--nk", "15,15", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    (row,) = res["runs"]
    fr = frames[1]
    m = fit_arx(fr[:, ch.U], fr[:, ch.F_T], fr[:, ch.E_Y], 4, 3, (15, 15), start=500)
    assert row["vaf"] == pytest.approx(m.vaf, abs=1e-9)
    assert np.allclose(row["a"], m.a) and row["stable"] is True
    assert (row["na"], row["nb"], row["nk_ft"], row["nk_ey"]) == (4, 3, 15, 15)


def test_analyze_uses_session_kinds(folder, tmp_path, capsys):
    d, _ = folder
    out = tmp_path / "rep"
    assert main(["analyze", str(d), "--out", str(out), "--nk", "15,15", "--max-order", "4",
                 "--json"]) == 0
    res = json.loads((out / "analysis.json").read_text())
    assert res["measurement_runs"] == ["run-002.lrrun", "run-003.lrrun"]
    assert (out / "report.html").stat().st_size > 10000
