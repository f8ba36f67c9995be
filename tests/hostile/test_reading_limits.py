"""Issue 13, findings 8, 9 and 13 (the reading cases): ``export /dev/zero`` took 8.5 GB, a
header with 200k channels took more than 30 s, a header whose measurement_start_tick is
10**15 was a traceback in analyze, and ``identify DIR`` said "no such run file".

What a file can make the reader allocate is bounded by the file's real size and sane limits
(sessions.runfile: MAX_FILE_BYTES, MAX_HEADER_BYTES, MAX_CHANNELS); each case runs as a real
process under an address-space cap and a time limit (limits, not timings)."""

from __future__ import annotations

import os

import pytest

from tests.hostile.corpus import pack_header, records
from tests.hostile.helpers import lrsim, one_line_error

CAP = 3 << 30
LIMIT_S = 60.0


def _capped(*args):
    return lrsim(*args, timeout=LIMIT_S, memory_cap=CAP)


READERS = [("export", "{f}", "--to", "csv", "--out", "{d}/x.csv"),
           ("replay", "{f}", "--verify"), ("identify", "{f}"), ("fit", "{f}")]


def _argv(cmd, f, d):
    return [a.format(f=f, d=d) for a in cmd]


@pytest.mark.parametrize("cmd", READERS, ids=lambda c: c[0])
def test_a_device_is_refused_without_reading_it(tmp_path, cmd):
    msg = one_line_error(_capped(*_argv(cmd, "/dev/zero", tmp_path)), cmd[0])
    assert msg == "/dev/zero: not a regular file (a run file is a .lrrun file)"


def test_a_file_larger_than_any_run_is_refused_unread(tmp_path):
    from sessions.runfile import MAX_FILE_BYTES

    p = tmp_path / "huge.lrrun"
    with open(p, "wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)  # sparse: no disk, and not read
    msg = one_line_error(_capped("export", p, "--to", "csv", "--out", tmp_path / "x"),
                         "export")
    assert msg == f"{p}: {MAX_FILE_BYTES + 1} bytes, larger than any run file " \
        f"(at most {MAX_FILE_BYTES})"


@pytest.mark.parametrize("n", [50_000, 200_000])
def test_a_header_with_too_many_channels_keeps_the_blocks(run12, tmp_path, n):
    raw = run12.read_bytes()
    recs = records(raw)
    h = dict(recs[0].rec)
    h["channels"] = {f"c{i}": "m" for i in range(n)}
    p = tmp_path / "wide.lrrun"
    p.write_bytes(pack_header(h) + raw[recs[0].end :])
    res = _capped("export", p, "--to", "npz", "--out", tmp_path / "x.npz")
    assert res.returncode == 0 and "1200 ticks, 16 channels" in res.stdout, res.stderr
    assert f"is damaged (a map of {n} entries in the header (at most 4096))" in res.stderr


def test_a_measurement_start_beyond_the_run(run12, tmp_path):
    raw = run12.read_bytes()
    recs = records(raw)
    h = dict(recs[0].rec)
    h["run"] = {**h["run"], "measurement_start_tick": 10**15}
    d = tmp_path / "data"
    d.mkdir()
    p = d / "run.lrrun"
    p.write_bytes(pack_header(h) + raw[recs[0].end :])
    res = _capped("analyze", d, "--out", tmp_path / "out", "--na", "4", "--nb", "3",
                  "--nk", "9,9")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "1 runs, 0 measurement runs, 1 left out" in res.stdout
    assert ("left out: the measurement starts at tick 1000000000000000, beyond the run's "
            "1200 ticks: no window") in res.stderr
    msg = one_line_error(_capped("identify", p), "identify")
    assert msg.endswith("the measurement starts at tick 1000000000000000, beyond the run's "
                        "1200 ticks: no window")


@pytest.mark.parametrize("cmd", READERS, ids=lambda c: c[0])
def test_a_folder_is_named_as_a_folder(tmp_path, cmd):
    msg = one_line_error(lrsim(*_argv(cmd, tmp_path, tmp_path)), cmd[0])
    assert msg.startswith(f"{tmp_path}: is a folder, not a run file"), msg
    assert "no such run file" not in msg
    if cmd[0] == "identify":
        assert msg == (f"{tmp_path}: is a folder, not a run file (give its .lrrun files, "
                       f"e.g. {tmp_path}{os.sep}*.lrrun; lrsim analyze reads a folder)")
