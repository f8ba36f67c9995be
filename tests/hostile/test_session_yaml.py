"""Issue 13, findings 9 and 12: a ``session.yaml`` that is a list, has ``runs: "x"`` or mixes
types was a traceback (or silently misread), and ``version: 99`` was accepted. Every reader
of a session folder (summary, analyze, the session runner) refuses it in one line that names
the file, the line and the key."""

from __future__ import annotations

import shutil

import pytest

from sessions.session import SessionRunner
from tests.hostile.helpers import lrsim, one_line_error

GOOD = """format: lrsim-session
version: 1
subject: S1
session: 1
status: measurement
runs:
- run: 1
  file: sub-S1_ses-01_run-001.lrrun
  kind: measurement
  complete: true
  excluded: false
  rms_ey_m: 0.2
"""

CASES = {
    "a-list": ("- a\n- b\n", "1", None,
               "not an lrsim session file (expected a mapping, got a list)"),
    "runs-text": (GOOD.split("runs:")[0] + 'runs: "x"\n', "6", "runs",
                  "expected a list, got text 'x'"),
    "run-as-text": (GOOD.replace("- run: 1", '- run: "1"'), "7", "runs[0].run",
                    "expected a whole number, got text '1'"),
    "excluded-text": (GOOD.replace("excluded: false", "excluded: maybe"), "11",
                      "runs[0].excluded", "expected true/false, got text 'maybe'"),
    "rms-list": (GOOD.replace("rms_ey_m: 0.2", "rms_ey_m: [1, 2]"), "12", "runs[0].rms_ey_m",
                 "expected a number or nothing, got a list [1, 2]"),
    "entry-text": (GOOD.split("runs:")[0] + "runs:\n- just text\n", "7", "runs[0]",
                   "expected a mapping (one run), got text 'just text'"),
    "version-99": (GOOD.replace("version: 1", "version: 99"), "2", "version",
                   "99 is not understood (this lrsim reads version 1)"),
    "format-other": (GOOD.replace("lrsim-session", "other"), "1", "format",
                     "'other' is not 'lrsim-session'"),
    "seed-base-huge": (GOOD + f"seed_base: {2**70}\n", "13", "seed_base",
                       f"{2**70} is not within 0..{2**64 - 1 - 10**6}"),
}


@pytest.fixture()
def session_dir(run12, tmp_path):
    d = tmp_path / "DATA" / "sub-S1" / "ses-01"
    d.mkdir(parents=True)
    shutil.copy(run12, d / "sub-S1_ses-01_run-001.lrrun")
    return d


def _expected(d, line, key, msg) -> str:
    side = d / "session.yaml"
    return f"{side}: {msg}" if key is None else f"{side}:{line}: {key}: {msg}"


@pytest.mark.parametrize("name", list(CASES))
def test_summary_and_analyze_refuse_a_bad_session_yaml(session_dir, tmp_path, name):
    text, line, key, msg = CASES[name]
    (session_dir / "session.yaml").write_text(text)
    want = _expected(session_dir, line, key, msg)
    assert one_line_error(lrsim("summary", session_dir, "--no-plot"), "summary") == want
    res = lrsim("analyze", tmp_path / "DATA", "--out", tmp_path / "out", "--na", "4",
                "--nb", "3", "--nk", "9,9")
    assert one_line_error(res, "analyze") == want


def test_a_good_session_yaml_still_reads(session_dir):
    (session_dir / "session.yaml").write_text(GOOD)
    res = lrsim("summary", session_dir, "--no-plot")
    assert res.returncode == 0 and "measurement" in res.stdout, res.stderr


@pytest.mark.parametrize("name", ["version-99", "runs-text", "excluded-text"])
def test_the_session_runner_refuses_to_resume_it(session_dir, name):
    from plant.errors import UsageError

    text, line, key, msg = CASES[name]
    (session_dir / "session.yaml").write_text(text)
    with pytest.raises(UsageError) as exc:
        SessionRunner(session_dir.parents[1], "S1", session=1)
    assert str(exc.value) == _expected(session_dir, line, key, msg)
