"""Issue 13, findings 1, 2 and 13: nothing a command did not write is written over; an
export never writes over its input nor over any run file, --force or not; a command may
replace its own earlier output (the README's first command, run twice)."""

from __future__ import annotations

import json
import os
import shutil

import pytest

from sessions.outputs import MANIFEST
from tests.hostile.helpers import digest, free_port, lrsim, refused


# ------------------------------------------------------------------ finding 1: export
@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
@pytest.mark.parametrize("case", ["its input", "input via ./", "another run file",
                                  "a renamed run file", "a hard link to the input",
                                  "a new .lrrun name"])
def test_export_never_writes_over_its_input_or_a_run_file(case, force, recorded, tmp_path):
    run = tmp_path / "r.lrrun"
    shutil.copy(recorded, run)
    other = tmp_path / "other.lrrun"
    shutil.copy(recorded, other)
    out = {"its input": "r.lrrun", "input via ./": "./r.lrrun",
           "another run file": "other.lrrun", "a renamed run file": "renamed.csv",
           "a hard link to the input": "link.csv", "a new .lrrun name": "new.lrrun"}[case]
    if case == "a renamed run file":
        shutil.copy(recorded, tmp_path / out)
    if case == "a hard link to the input":
        os.link(run, tmp_path / out)
    before = {p.name: digest(p) for p in tmp_path.iterdir()}
    p = lrsim("export", "r.lrrun", "--to", "csv", "--out", out, *(["--force"] * force),
              cwd=tmp_path)
    refused(p, out.lstrip("./") if "/" not in out.lstrip("./") else out)
    assert {p.name: digest(p) for p in tmp_path.iterdir()} == before  # byte for byte


# ------------------------------------------------------------------ finding 2: bridge log
def _bridge(tmp_path, log: str):
    return lrsim("bridge", "--platform", "null", "--endpoint",
                 f"tcp://127.0.0.1:{free_port()}", "--control",
                 f"tcp://127.0.0.1:{free_port()}", "--max-seconds", "0.2", "--log", log,
                 cwd=tmp_path, timeout=60)


def test_bridge_log_is_appended_never_truncated(tmp_path):
    assert _bridge(tmp_path, "b.jsonl").returncode == 0
    first = (tmp_path / "b.jsonl").read_bytes()
    assert _bridge(tmp_path, "b.jsonl").returncode == 0
    both = (tmp_path / "b.jsonl").read_bytes()
    assert both.startswith(first) and len(both) > len(first)  # the first run's record stays
    kinds = [json.loads(ln)["kind"] for ln in both.decode().splitlines()]
    assert kinds.count("header") == 2 and kinds.count("footer") == 2
    assert kinds[0] == "header" and kinds[-1] == "footer"


def test_bridge_log_after_a_torn_line_starts_on_its_own_line(tmp_path):
    assert _bridge(tmp_path, "b.jsonl").returncode == 0
    log = tmp_path / "b.jsonl"
    torn = log.read_bytes() + b'{"kind":"tick","k":9'  # as a kill -9 mid-write leaves it
    log.write_bytes(torn)
    assert _bridge(tmp_path, "b.jsonl").returncode == 0
    after = log.read_bytes()
    assert after.startswith(torn + b"\n")
    assert json.loads(after[len(torn) + 1:].splitlines()[0])["kind"] == "header"


@pytest.mark.parametrize("content", [b"%PDF-1.4 a paper\n", b"", "run file"],
                         ids=["document", "empty", "run file"])
def test_bridge_log_refuses_a_file_that_is_not_a_bridge_log(content, tmp_path, recorded):
    f = tmp_path / "b.jsonl"
    if content == "run file":
        shutil.copy(recorded, f)
    else:
        f.write_bytes(content)
    before = f.read_bytes()
    p = _bridge(tmp_path, "b.jsonl")
    if content == b"":  # nothing to lose: an empty file becomes the log
        assert p.returncode == 0 and json.loads(f.read_text().splitlines()[0])["kind"] \
            == "header"
        return
    refused(p, "b.jsonl", "not a bridge log")
    assert f.read_bytes() == before


# ------------------------------------------------------------------ finding 2: the rule
def _session(tmp_path, recorded):
    d = tmp_path / "ses"
    d.mkdir()
    shutil.copy(recorded, d / "r.lrrun")
    return d


CASES = {
    "summary --plot FILE": (["summary", "ses", "--plot", "paper.png"], "paper.png"),
    "summary (default)": (["summary", "ses"], "ses/learning_curve.png"),
    "analyze --out": (["analyze", "ses", "--out", "rep", "--na", "2", "--nb", "2",
                       "--nk", "1,1", "--no-fit"], "rep/report.html"),
    "reproduce --out": (["reproduce", "fig1", "--out", "figs"], "figs/fig1.csv"),
    "reproduce all --out": (["reproduce", "all", "--out", "figs", "--runs", "1",
                             "--no-plot"], "figs/fig1.csv"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_file_lrsim_did_not_write_needs_force(case, tmp_path, recorded):
    argv, victim = CASES[case]
    _session(tmp_path, recorded)
    f = tmp_path / victim
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_bytes(b"somebody's work\n")
    p = lrsim(*argv, cwd=tmp_path)
    refused(p, victim, "--force")
    assert f.read_bytes() == b"somebody's work\n"
    if case == "reproduce all --out":
        return  # minutes of figures; the rule is the same as reproduce fig1's
    p = lrsim(*argv, "--force", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert f.read_bytes() != b"somebody's work\n"


@pytest.mark.parametrize("case", ["summary --plot FILE", "reproduce --out"])
def test_a_run_file_is_never_replaced_even_with_force(case, tmp_path, recorded):
    argv, victim = CASES[case]
    _session(tmp_path, recorded)
    f = tmp_path / victim
    f.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(recorded, f)  # a run file under another name
    p = lrsim(*argv, "--force", cwd=tmp_path)
    refused(p, victim, "run file")
    assert digest(f) == digest(recorded)


def test_the_readme_first_command_runs_twice(tmp_path):
    """``lrsim reproduce fig6 --out out/fig6``, again: its own output is replaced."""
    for _ in range(2):
        p = lrsim("reproduce", "fig6", "--out", "out/fig6", cwd=tmp_path)
        assert p.returncode == 0, p.stderr
    names = sorted(x.name for x in (tmp_path / "out/fig6").iterdir())
    assert names == [MANIFEST, "fig6.csv", "fig6.png"]
    listed = json.loads((tmp_path / "out/fig6" / MANIFEST).read_text())["files"]
    for n in ("fig6.csv", "fig6.png"):
        assert listed[n]["sha256"] == digest(tmp_path / "out/fig6" / n)


@pytest.mark.parametrize("case", ["summary (default)", "analyze --out", "reproduce --out"])
def test_own_output_is_replaced_without_force(case, tmp_path, recorded):
    argv, victim = CASES[case]
    _session(tmp_path, recorded)
    for _ in range(2):
        p = lrsim(*argv, cwd=tmp_path)
        assert p.returncode == 0, p.stderr
    assert (tmp_path / victim).stat().st_size > 0


@pytest.mark.parametrize("damage", [b"{not json", b"[1, 2]", b'{"files": {"fig1.csv": 3}}',
                                    b""], ids=["torn", "a list", "wrong entry", "empty"])
def test_a_damaged_manifest_counts_as_empty(damage, tmp_path):
    assert lrsim("reproduce", "fig1", "--out", "f", "--no-plot", cwd=tmp_path).returncode == 0
    csv = tmp_path / "f/fig1.csv"
    before = csv.read_bytes()
    (tmp_path / "f" / MANIFEST).write_bytes(damage)
    refused(lrsim("reproduce", "fig1", "--out", "f", "--no-plot", cwd=tmp_path), "fig1.csv")
    assert csv.read_bytes() == before
    p = lrsim("reproduce", "fig1", "--out", "f", "--no-plot", "--force", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert json.loads((tmp_path / "f" / MANIFEST).read_text())["files"]["fig1.csv"][
        "sha256"] == digest(csv)


def test_an_edited_output_is_not_replaced(tmp_path):
    """Listed, but changed since lrsim wrote it: somebody's work now."""
    assert lrsim("reproduce", "fig1", "--out", "f", "--no-plot", cwd=tmp_path).returncode == 0
    csv = tmp_path / "f/fig1.csv"
    csv.write_text(csv.read_text() + "# my note\n")
    before = csv.read_bytes()
    refused(lrsim("reproduce", "fig1", "--out", "f", "--no-plot", cwd=tmp_path), "fig1.csv")
    assert csv.read_bytes() == before


# ------------------------------------------------------------------ finding 13: --plot DIR
@pytest.mark.parametrize("plot,written", [("shots", "shots/learning_curve.png"),
                                          ("curve", "curve.png"), ("c.png", "c.png")])
def test_summary_plot_names_what_it_writes(plot, written, tmp_path, recorded):
    _session(tmp_path, recorded)
    (tmp_path / "shots").mkdir()
    p = lrsim("summary", "ses", "--plot", plot, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert f"learning curve: {written}" in p.stdout
    assert (tmp_path / written).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (tmp_path / f"{plot}.png").exists() or plot == "curve"
