"""``lrsim calibrate stick`` with SDL's virtual joystick: the stick moved to its stops by a
pump listener (a real device changes at an event pump), the stops and the rest as printed;
refused with the numbers when the stick was not moved."""

from __future__ import annotations

import json

import pytest

from app.cli import main
from io_devices.sdl import PUMP


def _run(capsys, *argv) -> tuple[int, dict]:
    rc = main(["calibrate", "stick", *argv, "--json"])
    return rc, json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_the_stops_and_the_rest_of_a_virtual_stick(capsys):
    from io_devices.sdl import init_pygame
    from io_devices.sdl_virtual import VirtualJoystick, axis_to_raw

    init_pygame()
    with VirtualJoystick(axes=2) as vj:
        vj.set_axis(0, 0.05)
        moves = [-0.5, -0.8, -0.8, -0.3, 0.4, 0.9, 0.9, 0.5] + [0.05] * 1000

        def move(events) -> None:
            if moves:
                vj.set_axis(0, moves.pop(0))

        PUMP.add(move)
        try:
            rc, res = _run(capsys, "--joystick", str(vj.device_index), "--seconds", "1.5")
        finally:
            PUMP.remove(move)
        assert rc == 0 and res["ok"], res
        lo, c, hi = (axis_to_raw(v) / 32767 for v in (-0.8, 0.05, 0.9))
        assert (res["axis_min"], res["axis_centre"], res["axis_max"]) == pytest.approx(
            (lo, c, hi), abs=1e-4)
        assert res["joystick"] == vj.device_index and res["axis"] == 0
        # never moved: refused, naming the stop and the numbers
        vj.set_axis(0, 0.0)
        rc, res = _run(capsys, "--joystick", str(vj.device_index), "--seconds", "1")
        assert rc == 1 and not res["ok"] and "left stop" in res["error"], res


def test_calibrate_help_lists_both_targets(capsys):
    """``lrsim calibrate --help`` crashed (argparse read the remnant's "15 %" as a format)."""
    with pytest.raises(SystemExit) as e:
        main(["calibrate", "--help"])
    out = capsys.readouterr().out
    assert e.value.code == 0 and "remnant" in out and "stick" in out
