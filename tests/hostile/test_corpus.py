"""Issue 13, "Must show": the damaged-file corpus (``corpus.make_corpus``: truncations, byte
flips in the header, a block's header, payload and CRC, the footer and an event, splices from
another run, missing, duplicated and NaN blocks, impossible headers, garbage, an empty file,
zeros) through every command that reads a run file: replay --verify, export csv/mat/npz,
summary, identify, analyze and fit.

Every case ends in exit 0 with a warning, or exit 2 with one line (verify: exit 1 with its
one DIFFERS line is its answer to altered samples), never a traceback, within a time limit
and under an address-space cap; a file whose header is damaged still exports every block
of the original, value for value.

The commands run in driver subprocesses (``corpus_driver.py``: the real ``app.cli.main``
per argument vector) capped with RLIMIT_AS. LRSIM_CORPUS_FULL=1 adds truncations every
997 bytes and at every record boundary, flips every 53 bytes of the header and every 331 of
the rest, and analyze on every case (a few minutes).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.hostile.corpus import make_corpus, record

FULL = os.environ.get("LRSIM_CORPUS_FULL") == "1"
#: Limits, not timings: a reader that allocates without bound or hangs fails here.
ADDRESS_SPACE = 3 << 30
CASE_LIMIT_S = 60.0
BATCH_LIMIT_S = 1800.0 if FULL else 600.0
#: analyze writes an HTML report with figures (seconds per case): these cases by default.
ANALYZE = {"intact", "header-flip-200", "missing-block-run-in", "nan-block-window",
           "nan-blocks-most-of-window", "header-measurement-start-1e15", "garbage",
           "header-channel-not-in-blocks", "duplicated-block", "cut-37"}
DRIVER = Path(__file__).with_name("corpus_driver.py")
ROOT = Path(__file__).resolve().parents[2]


def _cap() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def _commands(case) -> list[list[str]]:
    f, d = str(case.path), case.path.parent
    cmds = [["replay", f, "--verify"]]
    cmds += [["export", f, "--to", fmt, "--out", str(d / f"out.{fmt}")]
             for fmt in ("csv", "mat", "npz")]
    cmds += [["summary", str(d), "--no-plot"], ["identify", f, "--nk", "9,9"], ["fit", f]]
    if FULL or case.name in ANALYZE:
        cmds.append(["analyze", str(d), "--out", str(d / "report"), "--na", "4", "--nb", "3",
                     "--nk", "9,9"])
    return cmds


def _run_batches(jobs: list[list[str]], tmp: Path, n: int = 2) -> list[dict]:
    """The jobs split over ``n`` capped driver processes run side by side."""
    parts = [jobs[i::n] for i in range(n)]
    procs = []
    for i, part in enumerate(parts):
        jf = tmp / f"jobs{i}.json"
        jf.write_text(json.dumps(part))
        env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
               "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
        procs.append(subprocess.Popen([sys.executable, str(DRIVER), str(jf)], cwd=tmp,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      preexec_fn=_cap, env=env))
    out: list[dict] = []
    for p in procs:
        try:
            so, se = p.communicate(timeout=BATCH_LIMIT_S)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate()
            pytest.fail(f"a corpus driver did not finish within {BATCH_LIMIT_S:g} s")
        assert p.returncode == 0, se.decode(errors="replace")[-3000:]
        out += json.loads(so)
    return out


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("corpus")
    base = record(tmp / "base.lrrun", seed=3)
    other = record(tmp / "other.lrrun", seed=4)
    cases = make_corpus(base, other, tmp / "cases", full=FULL)
    jobs, owner = [], {}
    for c in cases:
        for argv in _commands(c):
            owner[json.dumps(argv)] = c
            jobs.append(argv)
    results = _run_batches(jobs, tmp)
    for r in results:
        r["case"] = owner[json.dumps(r["argv"])]
    return base, cases, results


def _problems(r: dict) -> list[str]:
    cmd, case = r["argv"][0], r["case"]
    label = f"{case.name}: {' '.join(r['argv'][:1] + r['argv'][2:3])}"
    err = [ln for ln in r["stderr"].splitlines() if ln.strip()]
    other = [ln for ln in err if not ln.startswith(f"lrsim {cmd}: warning: ")]
    out = []
    if r["traceback"] or "Traceback" in r["stderr"]:
        out.append(f"{label}: traceback {(r['traceback'] or r['stderr'])[-400:]}")
    if r["seconds"] > CASE_LIMIT_S:
        out.append(f"{label}: took {r['seconds']:.1f} s")
    rc = r["rc"]
    if rc == 2:
        if len(other) != 1 or not other[0].startswith(f"lrsim {cmd}: "):
            out.append(f"{label}: exit 2 with {len(other)} lines: {other[:3]}")
    elif rc == 1 and cmd == "replay":
        lines = r["stdout"].strip().splitlines()
        if len(lines) != 1 or not ("DIFFERS" in lines[0] or "NOT verified" in lines[0]):
            out.append(f"{label}: exit 1 without its one line: {lines[:3]}")
    elif rc == 0:
        if other:
            out.append(f"{label}: exit 0 with other output on stderr: {other[:3]}")
        if not case.intact and not case.undetectable and not err:
            out.append(f"{label}: exit 0 without a warning")
        if case.intact and err:
            out.append(f"{label}: warnings on the intact run: {err[:3]}")
    else:
        out.append(f"{label}: exit {rc}: {err[-2:]}")
    return out


def test_every_reading_command_ends_in_a_warning_or_one_line(corpus):
    _, cases, results = corpus
    assert len(cases) >= 40 and {r["argv"][0] for r in results} == {
        "replay", "export", "summary", "identify", "fit", "analyze"}
    problems = [p for r in results for p in _problems(r)]
    assert problems == [], "\n".join(problems)


def test_the_intact_run_passes_every_command(corpus):
    _, _, results = corpus
    mine = [r for r in results if r["case"].intact]
    assert {r["argv"][0]: r["rc"] for r in mine} == {
        "replay": 0, "export": 0, "summary": 0, "identify": 0, "analyze": 0,
        "fit": 2}  # fit: a 12 s run holds 7 s of window; it needs 10 (one line, exit 2)
    assert all("verified" in r["stdout"] for r in mine if r["argv"][0] == "replay")


def test_header_damaged_files_export_their_intact_blocks(corpus):
    """Every header-damaged case exports all 1200 ticks of all channels, bit for bit."""
    from sessions.runfile import read_run

    base, cases, results = corpus
    good = read_run(base)
    damaged = [c for c in cases if c.header_damaged]
    assert len(damaged) >= 7
    for c in damaged:
        r = next(r for r in results if r["case"] is c and r["argv"][:4] ==
                 ["export", str(c.path), "--to", "npz"])
        assert r["rc"] == 0, (c.name, r["stderr"])
        assert "the header" in r["stderr"] and "damaged" in r["stderr"], c.name
        assert "1200 ticks, 16 channels" in r["stdout"], (c.name, r["stdout"])
        with np.load(c.path.parent / "out.npz") as z:
            for name, arr in good.channels.items():
                assert z[name].tobytes() == arr.tobytes(), (c.name, name)


def test_verify_finds_what_the_file_cannot_show(corpus):
    """A block of another run at the same ticks without the run's header_crc32 (an old
    file's) passes its own CRC: only the re-simulation tells, and says where."""
    _, _, results = corpus
    r = next(r for r in results if r["case"].name == "splice-other-block-no-run-crc"
             and r["argv"][0] == "replay")
    assert r["rc"] == 1 and "DIFFERS at tick 300" in r["stdout"], r["stdout"]
    r = next(r for r in results if r["case"].name == "splice-other-block"
             and r["argv"][0] == "export" and r["argv"][3] == "csv")
    assert r["rc"] == 0 and "belongs to another run" in r["stderr"], r["stderr"]
