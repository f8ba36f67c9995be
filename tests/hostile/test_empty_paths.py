"""Issue 13, finding 3: an empty path is an error (exit 2) for every option and argument
that names a file or folder; ``--record ""`` recorded nothing and exited 0."""

from __future__ import annotations

import pytest

from tests.hostile.helpers import lrsim, refused

CASES = [
    ("headless", "--duration", "1", "--record", ""),
    ("headless", "--duration", "1", "--config", ""),
    ("run", "--input", "model", "--duration", "1", "--record", ""),
    ("run", "--input", "model", "--duration", "1", "--screenshots", ""),
    ("run", "--subject", "S1", "--data", ""),
    ("run", "--subject", "S1", "--protocol", ""),
    ("export", "", "--to", "csv", "--out", "x.csv"),
    ("export", "r.lrrun", "--to", "csv", "--out", ""),
    ("replay", "", "--verify"),
    ("replay", "r.lrrun", "--screenshots", ""),
    ("summary", ""),
    ("summary", ".", "--plot", ""),
    ("identify", ""),
    ("fit", ""),
    ("analyze", "", "--out", "rep"),
    ("analyze", ".", "--out", ""),
    ("simulate-study", "--data", "", "--subjects", "FB"),
    ("reproduce", "fig1", "--out", ""),
    ("reproduce", "all", "--out", ""),
    ("bridge", "--log", "", "--max-seconds", "0.1"),
    ("bridge", "--curve", "", "--max-seconds", "0.1"),
    ("bridge", "keys", ""),
    ("bench", "record", "--dir", ""),
    ("preflight", "--data", ""),
    ("config", "--config", ""),
]


@pytest.mark.parametrize("argv", CASES, ids=[" ".join(a or '""' for a in c) for c in CASES])
def test_an_empty_path_is_refused(argv, tmp_path):
    p = lrsim(*argv, cwd=tmp_path, timeout=120)
    refused(p, "an empty path", last_line=True)
    assert not list(tmp_path.iterdir())  # nothing written, not even into "."
