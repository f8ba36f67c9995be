"""The analysis commands from the command line: reproduce fig8 (each model at the order the
plateau rule gives follows Eq. 19; at a given order the table and CSVs give the numbers where
a model does not), bench identify agreement, bad input -> exit 2."""

from __future__ import annotations

import csv

from app.cli import main

#: What the plateau rule chooses on the noise-free runs (pilot_models.order).
FIG8_ORDERS = {"FB": (3, 3), "RFF": (3, 3), "LFF": (3, 3), "RLFF": (5, 5)}


def _rows(path):
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_reproduce_fig8_every_model_follows_eq19(tmp_path, capsys):
    """``lrsim reproduce fig8 --out D``, noise-free: all four models within 2.5 dB / 8 deg
    of Eq. 19 over 0.3-6 rad/s, at orders chosen per model and stated in the CSV."""
    assert main(["reproduce", "fig8", "--out", str(tmp_path), "--no-plot"]) == 0
    out = capsys.readouterr().out
    assert "FB (3,3), RFF (3,3), LFF (3,3), RLFF (5,5)" in out and "plateau rule" in out
    rows = {r["model"]: r for r in _rows(tmp_path / "fig8_summary.csv")}
    assert list(rows) == ["FB", "RFF", "LFF", "RLFF"]
    for m, r in rows.items():
        assert (int(r["na"]), int(r["nb"])) == FIG8_ORDERS[m]
        assert r["order_rule"] == "plateau rule on the noise-free run"
        assert r["follows_eq19"] == "True" and r["note"] == "" and r["stable_runs"] == "1"
        assert float(r["max_err_db_0.3_6"]) < 2.5 and float(r["max_err_deg_0.3_6"]) < 8.0, m
        assert float(r["mean_vaf_pct"]) > 99.99
    per_run = _rows(tmp_path / "fig8_vaf.csv")
    assert len(per_run) == 4 and all(float(r["vaf_pct"]) > 99.9 for r in per_run)
    assert all(float(r["var_remnant_over_var_u"]) == 0.0 for r in per_run)
    orders = _rows(tmp_path / "fig8_orders.csv")
    chosen = {r["model"]: (int(r["na"]), int(r["nb"])) for r in orders if r["chosen"] == "True"}
    assert chosen == FIG8_ORDERS
    rlff = [r for r in orders if r["model"] == "RLFF"]
    assert [(r["na"], r["all_stable"]) for r in rlff if r["nb"] == "3"] == [
        ("3", "True"), ("4", "False")]  # ARX(4,3) of RLFF: no stable model
    assert "cannot" not in out and "s^3" not in out


def test_reproduce_fig8_at_a_given_order_says_where_it_misses(tmp_path, capsys):
    """--na 4 --nb 3 for every model: RLFF misses Eq. 19 and the note gives the numbers
    (dB, deg, unstable fits), no structural claim."""
    assert main(["reproduce", "fig8", "--out", str(tmp_path), "--no-plot", "--na", "4",
                 "--nb", "3"]) == 0
    out = capsys.readouterr().out
    rows = {r["model"]: r for r in _rows(tmp_path / "fig8_summary.csv")}
    assert all((r["na"], r["nb"], r["order_rule"]) == ("4", "3", "--na/--nb")
               for r in rows.values())
    for m in ("FB", "RFF", "LFF"):
        assert rows[m]["follows_eq19"] == "True"
    assert float(rows["FB"]["max_err_db_0.3_6"]) < 2.5
    assert float(rows["FB"]["max_err_deg_0.3_6"]) < 8.0
    r = rows["RLFF"]
    assert r["follows_eq19"] == "False" and r["stable_runs"] == "0"
    db, deg = float(r["max_err_db_0.3_6"]), float(r["max_err_deg_0.3_6"])
    assert db > 20 and deg > 100
    assert r["note"] == (f"ARX(4,3) misses Eq. 19 by {db:.1f} dB / {deg:.1f} deg in 0.3-6.0 "
                         "rad/s (tolerance 2.5 dB / 8 deg); 1 of 1 ARX(4,3) fits unstable")
    assert r["note"] in out and "s^3" not in out and "cannot" not in out
    assert not (tmp_path / "fig8_orders.csv").exists()
    assert main(["reproduce", "fig8", "--out", str(tmp_path), "--na", "4"]) == 2
    assert "give both" in capsys.readouterr().err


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
