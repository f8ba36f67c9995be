"""Exports read back with the other tools' own readers equal the recorded arrays."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io

from app.cli import main as cli
from sessions.runfile import read_run


def _csv(path):
    lines = path.read_text(encoding="utf-8").splitlines()
    comments = [s for s in lines if s.startswith("#")]
    names = lines[len(comments)].split(",")
    arr = np.loadtxt(path, delimiter=",", skiprows=len(comments) + 1, ndmin=2)
    return comments, names, arr


def test_csv_mat_npz_equal_the_recording(model_run, tmp_path, capsys):
    d = read_run(model_run)
    outs = {fmt: tmp_path / f"x.{fmt}" for fmt in ("csv", "mat", "npz")}
    for fmt, out in outs.items():
        assert cli(["export", str(model_run), "--to", fmt, "--out", str(out)]) == 0
    assert capsys.readouterr().err == ""  # a whole file: no warning
    comments, names, arr = _csv(outs["csv"])
    assert names == list(d.channels)
    units = [s for s in comments if s.startswith("# units: ")][0][len("# units: "):].split(",")
    assert units == [d.units[n] for n in names] and units[names.index("phi")] == "rad"
    assert any(s.startswith("# run: ") and '"pilot":"RLFF"' in s for s in comments)
    m = scipy.io.loadmat(outs["mat"])
    z = np.load(outs["npz"])
    for i, name in enumerate(names):
        assert np.array_equal(arr[:, i], d.channels[name]), name  # %.17g round-trips
        assert np.array_equal(m[name].ravel(), d.channels[name]), name
        assert np.array_equal(z[name], d.channels[name]), name
    meta = m["meta"][0, 0]
    assert float(meta["rate_hz"][0, 0]) == 100.0
    assert str(meta["units"][0, 0]["y"][0]) == "m"
    assert json.loads(str(meta["header_json"][0]))["run"]["seed"] == 3
    zm = json.loads(str(z["metadata"]))
    assert zm["run"]["pilot"] == "RLFF" and zm["footer"]["complete"] is True
    assert zm["units"]["e_y"] == "m"


def test_torn_file_exports_with_a_warning_and_no_overwrite(model_run, tmp_path, capsys):
    raw = model_run.read_bytes()
    torn = tmp_path / "torn.lrrun"
    torn.write_bytes(raw[: len(raw) // 3])
    d = read_run(torn)
    out = tmp_path / "t.csv"
    assert cli(["export", str(torn), "--to", "csv", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "incomplete" in err and "mid-record" in err
    comments, names, arr = _csv(out)
    assert arr.shape == (d.n_ticks, len(names))
    assert np.array_equal(arr[:, names.index("y")], d.channels["y"])
    assert "# complete: false" in "\n".join(comments)
    before = out.read_bytes()
    assert cli(["export", str(torn), "--to", "csv", "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err and out.read_bytes() == before
    assert cli(["export", str(model_run), "--to", "csv", "--out", str(out), "--force"]) == 0
    assert out.read_bytes() != before
    assert not list(tmp_path.glob(".*tmp*"))


def test_bad_input_is_one_line(tmp_path, capsys):
    junk = tmp_path / "junk.lrrun"
    junk.write_bytes(b"\x00" * 50)
    assert cli(["export", str(junk), "--to", "npz", "--out", str(tmp_path / "o.npz")]) == 2
    err = capsys.readouterr().err
    assert "not an lrsim run file" in err and len(err.strip().splitlines()) == 1
    with pytest.raises(SystemExit):
        cli(["export", str(junk), "--to", "xls", "--out", "o"])
