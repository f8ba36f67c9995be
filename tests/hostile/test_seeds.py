"""Issue 13, findings 7 and 9: a seed of 2**64 or more was stored in the header as text, and
``replay --verify`` then falsely reported ``DIFFERS at tick 1``; ``--seed -1`` (headless,
run, a replayed header) was a numpy traceback. Seeds are whole numbers within 0..2**64 - 1:
anything else is one line and exit 2, at the command line and in a replayed header."""

from __future__ import annotations

import pytest

from tests.hostile.corpus import pack_header, records
from tests.hostile.helpers import lrsim, one_line_error

RANGE = "a seed is a whole number within 0..18446744073709551615 (2**64 - 1)"


@pytest.mark.parametrize("seed", ["-1", str(2**64), str(10**30)])
@pytest.mark.parametrize("cmd", ["headless", "run"])
def test_a_seed_out_of_range_is_one_line(tmp_path, cmd, seed):
    extra = ["--input", "model"] if cmd == "run" else []
    res = lrsim(cmd, *extra, "--seed", seed, "--duration", "0.5",
                "--record", tmp_path / "r.lrrun")
    assert one_line_error(res, cmd) == f"--seed {seed}: {RANGE}"
    assert not (tmp_path / "r.lrrun").exists()


def test_the_largest_seed_is_a_seed(tmp_path):
    p = tmp_path / "r.lrrun"
    res = lrsim("headless", "--seed", str(2**64 - 1), "--duration", "0.3", "--record", p)
    assert res.returncode == 0, res.stderr
    assert lrsim("replay", p, "--verify").returncode == 0


@pytest.mark.parametrize("seed", [str(2**64), -1, 2.5, None])
def test_a_replayed_header_with_a_bad_seed_is_one_line_not_differs(run12, tmp_path, seed):
    raw = run12.read_bytes()
    recs = records(raw)
    h = dict(recs[0].rec)
    h["run"] = {**h["run"], "seed": seed}
    p = tmp_path / "seed.lrrun"
    p.write_bytes(pack_header(h) + raw[recs[0].end :])
    res = lrsim("replay", p, "--verify")
    assert "DIFFERS" not in res.stdout
    assert one_line_error(res, "replay") == f"{p}: the header's seed {seed!r}: {RANGE}"
