"""docs/FORMAT.md's plain-Python reader works on a real recording, whole and torn."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from sessions.runfile import read_run

DOC = Path(__file__).resolve().parents[2] / "docs" / "FORMAT.md"


def _doc_reader():
    text = DOC.read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert len(code.strip().splitlines()) <= 13  # short enough to copy by hand
    ns: dict = {}
    exec(code, ns)  # noqa: S102 - the documentation's own example
    return ns["read_lrrun"]


def test_doc_reader_on_a_real_file(model_run, tmp_path):
    read_lrrun = _doc_reader()
    header, data, events, footer = read_lrrun(str(model_run))
    ours = read_run(model_run)
    assert header == ours.header and footer == ours.footer and events == ours.events
    assert set(data) == set(ours.channels)
    for name in data:
        assert np.array_equal(data[name], ours.channels[name])
    torn = tmp_path / "torn.lrrun"
    raw = model_run.read_bytes()
    torn.write_bytes(raw[: len(raw) * 2 // 3])
    header, data, events, footer = read_lrrun(str(torn))
    assert footer is None and len(data["t"]) == read_run(torn).n_ticks > 0
