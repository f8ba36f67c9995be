"""Issue 13, findings 9 and 10: a full disk (a 200 KiB tmpfs of the test's own, real bytes)
while recording, exporting, writing figures, a learning curve or screenshots: exit 2, one
line, no traceback; a recording keeps its blocks and its footer; nothing half-written, no
0-byte PNG listed as taken."""

from __future__ import annotations

import json
import shutil

import pytest

from sessions.runfile import read_run
from tests.hostile.helpers import lrsim, refused


def _fill(disk) -> None:
    """The file system full to the last byte."""
    with open(disk / "filler", "wb", buffering=0) as f:
        try:
            while f.write(b"\0" * 4096):
                pass
        except OSError:
            pass


@pytest.mark.parametrize("command", [["headless"], ["headless", "--realtime"]],
                         ids=["headless", "realtime"])
def test_recording_on_a_full_disk_keeps_blocks_and_footer(command, small_disk, tmp_path):
    rec = small_disk / "r.lrrun"
    dur = "60" if "--realtime" not in command else "8"
    if "--realtime" in command:  # 8 s real time: the disk must fill within it
        (small_disk / "ballast").write_bytes(b"\0" * 120_000)
    p = lrsim(*command, "--duration", dur, "--record", rec, cwd=tmp_path)
    line = refused(p, str(rec), "No space left on device")
    data = read_run(rec)
    assert data.footer is not None, data.notes  # the torn record was cut, the footer fits
    assert not data.complete and data.n_ticks > 0
    assert data.footer["ticks"] == data.n_ticks and f"keeps {data.n_ticks} ticks" in line
    assert "No space left on device" in data.footer["reason"]
    assert not any("mid-record" in n or "damaged" in n for n in data.notes), data.notes


def test_recording_when_not_even_the_header_fits(small_disk, tmp_path):
    _fill(small_disk)
    rec = small_disk / "r.lrrun"
    refused(lrsim("headless", "--duration", "2", "--record", rec, cwd=tmp_path),
            str(rec), "No space left on device")
    assert not rec.exists()  # no torn header left behind


@pytest.mark.parametrize("fmt", ["csv", "mat", "npz"])
def test_export_on_a_full_disk(fmt, small_disk, tmp_path, recorded):
    out = small_disk / f"x.{fmt}"
    _fill(small_disk)
    refused(lrsim("export", recorded, "--to", fmt, "--out", out, cwd=tmp_path), str(out),
            "No space left on device")
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]  # no temporary left


@pytest.mark.parametrize("argv", [["reproduce", "fig1", "--out", "{d}/f"],
                                  ["summary", "{s}", "--plot", "{d}/c.png"]],
                         ids=["reproduce", "summary --plot"])
def test_figures_on_a_full_disk(argv, small_disk, tmp_path, recorded):
    ses = tmp_path / "ses"
    ses.mkdir()
    shutil.copy(recorded, ses)
    _fill(small_disk)
    p = lrsim(*[a.format(d=small_disk, s=ses) for a in argv], cwd=tmp_path)
    refused(p, "No space left on device")
    left = [p for p in small_disk.rglob("*") if p.is_file() and p.name != "filler"]
    assert left == []


def test_screenshots_on_a_full_disk_are_not_listed_as_taken(small_disk, tmp_path):
    shots = small_disk / "shots"
    shots.mkdir()
    _fill(small_disk)
    p = lrsim("run", "--input", "model", "--duration", "1.5", "--screenshots", shots,
              "--screenshot-at", "0.5,1.0", "--json", cwd=tmp_path)
    refused(p, "outside_t000.50.png", "No space left on device")
    assert list(shots.iterdir()) == []  # no 0-byte PNG


def test_screenshots_with_room_are_whole_pngs(tmp_path):
    """The same command with room: both PNGs, listed, whole."""
    shots = tmp_path / "shots"
    p = lrsim("run", "--input", "model", "--duration", "1.5", "--screenshots", shots,
              "--screenshot-at", "0.5,1.0", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    listed = json.loads(p.stdout.strip().splitlines()[-1])["timing"]["screenshots"]
    assert [s.rsplit("/", 1)[-1] for s in listed] == ["outside_t000.50.png",
                                                      "outside_t001.00.png"]
    for s in listed:
        assert (tmp_path / s if not s.startswith("/") else __import__("pathlib").Path(s)) \
            .read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
