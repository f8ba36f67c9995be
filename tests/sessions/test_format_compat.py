"""The compatibility rule of docs/FORMAT.md on a real old file: a run recorded by main at
732bcd9 (before the run builder and the layers) still reads, replays, verifies and exports,
with the samples and measures it was recorded with."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from sessions.runfile import read_run

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "v1_732bcd9_rlff_seed3.lrrun"
FILE_SHA256 = "123d8c9783c363bfce31a9eb26017e57acb7db59cc8f5050b059e7aeab94c99b"
#: sha256 of the float64 bytes of these channels, in this order, as recorded
CHANNELS = ("stick", "u", "phi", "y", "e_y", "f_t", "f_d", "remnant")
CHANNELS_SHA256 = "4f315dad9abbee3fc8c0764f4bea7c15107996e0be22d21ef6f61e967ae8b90f"
RMS, MAX = 0.18791960052321324, 0.31959235810558806


def test_the_fixture_is_the_file_recorded_then():
    assert hashlib.sha256(FIXTURE.read_bytes()).hexdigest() == FILE_SHA256


def test_it_reads_with_its_samples_and_measures():
    d = read_run(FIXTURE)
    assert d.complete and d.n_ticks == 700 and not d.notes
    assert d.run["input"] == "model" and d.run["pilot"] == "RLFF" and d.run["seed"] == 3
    h = hashlib.sha256()
    for c in CHANNELS:
        h.update(d.channels[c].tobytes())
    assert h.hexdigest() == CHANNELS_SHA256
    assert d.footer["metrics"]["rms_ey_m"] == RMS and d.footer["metrics"]["max_ey_m"] == MAX
    m = d.metrics()  # from the samples, in one sum (the loop sums block by block)
    assert m["rms_ey_m"] == pytest.approx(RMS, rel=1e-14) and m["max_ey_m"] == MAX
    assert d.config.pilot.model == "RLFF"  # the header's config still builds


def test_it_verifies_bit_for_bit(capsys):
    assert main(["replay", str(FIXTURE), "--verify", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["ok"] and res["ticks"] == 700 and res["modes"] == ["stick", "model"]


def test_it_replays_in_a_window_to_the_same_measures(tmp_path, capsys):
    cfg = tmp_path / "lab.yaml"
    cfg.write_text("display: {width: 320, height: 180, score_seconds: 0.0}\n")
    assert main(["replay", str(FIXTURE), "--speed", "50", "--config", str(cfg), "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["complete"] and res["ticks"] == 700
    assert res["rms_ey_m"] == RMS and res["max_ey_m"] == MAX


def test_it_exports(tmp_path, capsys):
    out = tmp_path / "old.npz"
    assert main(["export", str(FIXTURE), "--to", "npz", "--out", str(out)]) == 0
    z = np.load(out)
    d = read_run(FIXTURE)
    for c in CHANNELS:
        assert z[c].tobytes() == d.channels[c].tobytes()
