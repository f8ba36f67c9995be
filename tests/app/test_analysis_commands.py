"""The analysis commands from the command line: reproduce fig8 (its table and CSVs say where
low-order ARX follows Eq. 19 and where not), bench identify agreement, bad input -> exit 2."""

from __future__ import annotations

import csv

from app.cli import main


def test_reproduce_fig8_table(tmp_path, capsys):
    assert main(["reproduce", "fig8", "--out", str(tmp_path), "--no-plot"]) == 0
    out = capsys.readouterr().out
    assert "RLFF" in out and "s^3" in out
    with (tmp_path / "fig8_summary.csv").open() as fh:
        rows = {r["model"]: r for r in csv.DictReader(fh)}
    assert rows["FB"]["follows_eq19"] == "True" and rows["LFF"]["follows_eq19"] == "True"
    assert float(rows["FB"]["max_err_db_0.3_6"]) < 2.5
    assert float(rows["FB"]["max_err_deg_0.3_6"]) < 8.0
    assert rows["RLFF"]["follows_eq19"] == "False" and "s^3" in rows["RLFF"]["note"]
    with (tmp_path / "fig8_vaf.csv").open() as fh:
        per_run = list(csv.DictReader(fh))
    assert len(per_run) == 4 and float(per_run[0]["vaf_pct"]) > 99.9


def test_bench_identify_ways_agree(capsys):
    assert main(["bench", "identify", "--runs", "1", "--repeats", "1", "--json"]) == 0
    import json

    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["order_search_fits"] == 64 and res["vaf_difference_pct"] < 1e-6


def test_bad_input_exits_2(tmp_path, capsys):
    bad = tmp_path / "x.lrrun"
    bad.write_bytes(b"not a run file")
    assert main(["identify", str(tmp_path / "missing.lrrun")]) == 2
    assert "no such run file" in capsys.readouterr().err
    assert main(["identify", str(bad)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert main(["analyze", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["analyze", str(empty), "--out", str(tmp_path / "o")]) == 2
    assert "no .lrrun files" in capsys.readouterr().err
    assert main(["reproduce", "fig9", "--out", str(tmp_path), "--runs", "0"]) == 2
