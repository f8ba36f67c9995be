"""Issue 13, findings 9 and 13 (the writing cases): a 300-character name, an unwritable
folder, a file where a folder belongs, a plot that is no PNG: exit 2, one line that says
what is really wrong, no traceback, nothing written."""

from __future__ import annotations

import shutil

import pytest

from tests.hostile.helpers import lrsim, refused

LONG = "a" * 300


@pytest.mark.parametrize("argv", [
    ["headless", "--duration", "1", "--record", f"{LONG}.lrrun"],
    ["run", "--input", "model", "--duration", "1", "--record", f"{LONG}.lrrun"],
    ["export", "{run}", "--to", "csv", "--out", f"{LONG}.csv"],
    ["reproduce", "fig1", "--out", LONG],
    ["summary", "{ses}", "--plot", f"{LONG}.png"],
], ids=["headless --record", "run --record", "export --out", "reproduce --out",
        "summary --plot"])
def test_a_name_too_long(argv, tmp_path, recorded):
    ses = tmp_path / "ses"
    ses.mkdir()
    shutil.copy(recorded, ses / "r.lrrun")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    p = lrsim(*[a.format(run=ses / "r.lrrun", ses=ses) for a in argv], cwd=tmp_path)
    refused(p, "too long")
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


@pytest.mark.parametrize("argv", [
    ["headless", "--duration", "1", "--record", "{ro}/r.lrrun"],
    ["export", "{run}", "--to", "csv", "--out", "{ro}/x.csv"],
    ["reproduce", "fig1", "--out", "{ro}"],
    ["reproduce", "fig1", "--out", "{ro}/new"],
    ["summary", "{ses}", "--plot", "{ro}/c.png"],
    ["analyze", "{ses}", "--out", "{ro}"],
    ["run", "--subject", "S1", "--data", "{ro}"],
    ["simulate-study", "--data", "{ro}/d", "--subjects", "FB"],
    ["bench", "record", "--dir", "{ro}"],
    ["run", "--input", "model", "--duration", "1", "--screenshots", "{ro}"],
], ids=["headless --record", "export --out", "reproduce --out", "reproduce --out new",
        "summary --plot", "analyze --out", "run --data", "simulate-study --data",
        "bench record --dir", "run --screenshots"])
def test_an_unwritable_folder(argv, read_only_dir, tmp_path, recorded):
    ses = tmp_path / "ses"
    ses.mkdir()
    shutil.copy(recorded, ses / "r.lrrun")
    p = lrsim(*[a.format(ro=read_only_dir, run=ses / "r.lrrun", ses=ses) for a in argv],
              cwd=tmp_path)
    refused(p, str(read_only_dir), "ead-only file system")


@pytest.mark.parametrize("argv,line", [
    (["analyze", "{ses}", "--out", "F"], "F: is a file, not a folder"),
    (["bench", "record", "--dir", "F"], "F: is a file, not a folder"),
    (["run", "--subject", "S1", "--data", "F"], "F: is a file, not a folder"),
    (["simulate-study", "--data", "F", "--subjects", "FB"], "F: is a file, not a folder"),
    (["reproduce", "fig1", "--out", "F/x"], "F: is a file, not a folder (a parent of F/x)"),
    (["run", "--input", "model", "--duration", "1", "--screenshots", "F"],
     "F: is a file, not a folder"),
    # finding 13: not "already exists": the parent is a file
    (["headless", "--duration", "1", "--record", "F/x.lrrun"],
     "F/x.lrrun: F is a file, not a folder"),
    (["run", "--input", "model", "--duration", "1", "--record", "F/x.lrrun"],
     "F/x.lrrun: F is a file, not a folder"),
    (["export", "{run}", "--to", "csv", "--out", "F/x.csv"], "F/x.csv: F is a file, not a "
     "folder"),
    (["summary", "{ses}", "--plot", "x.lrrun"], "the learning curve is a PNG; name a .png file"),
    (["summary", "{ses}", "--plot", "F/c.png"], "F/c.png: F is a file, not a folder"),
], ids=["analyze --out FILE", "bench record --dir FILE", "run --data FILE",
        "simulate-study --data FILE", "reproduce --out FILE/x", "run --screenshots FILE",
        "headless --record FILE/x", "run --record FILE/x", "export --out FILE/x",
        "summary --plot x.lrrun", "summary --plot FILE/x"])
def test_a_file_where_a_folder_belongs(argv, line, tmp_path, recorded):
    ses = tmp_path / "ses"
    ses.mkdir()
    shutil.copy(recorded, ses / "r.lrrun")
    (tmp_path / "F").write_bytes(b"a file\n")
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    p = lrsim(*[a.format(run=ses / "r.lrrun", ses=ses) for a in argv], cwd=tmp_path)
    assert refused(p, line).endswith(line)
    assert (tmp_path / "F").read_bytes() == b"a file\n"
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before
