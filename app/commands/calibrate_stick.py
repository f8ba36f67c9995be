"""``lrsim calibrate stick``: the joystick axis's stops and rest, for a single run's config
(a session measures them itself at its start, on its window, and keeps them in session.yaml).

The same routine as the session's (``io_devices.joystick.StickCalibrator``), read from the
terminal: for ``--seconds`` the axis is read 100 times a second while the subject moves the
stick to both stops and, for the last second, lets it go. Prints the ``input`` lines for a lab
config; exit 1 (with the numbers) when a stop was not reached or the stick did not rest."""

from __future__ import annotations

import argparse

HELP = "the joystick axis's stops and centre (move to both stops, let go): input.axis_* lines"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg

    p.add_argument("--joystick", type=int, default=None, metavar="N",
                   help="joystick index (default input.joystick)")
    p.add_argument("--axis", type=int, default=None, metavar="N",
                   help="joystick axis (default input.axis)")
    p.add_argument("--seconds", type=float, default=6.0, metavar="S",
                   help="how long to read (default 6): stops first, at rest the last second")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    add_config_arg(p)


def main(args: argparse.Namespace) -> int:
    import time

    from app.commands.common import config_from_args, print_json
    from app.errors import UsageError
    from io_devices.joystick import JoystickSource, StickCalibrator
    from io_devices.sdl import PUMP

    if not 1.0 <= args.seconds <= 120.0:
        raise UsageError(f"--seconds {args.seconds:g}: must be within 1..120")
    cfg = config_from_args(args)
    src = JoystickSource(cfg, index=args.joystick, axis=args.axis)
    print(f"calibrating joystick {src.index} ({src.name}), axis {src.axis}: move the stick to "
          f"both stops now, and let it go for the last second ({args.seconds:g} s)",
          flush=True)
    cal = StickCalibrator()
    t0 = time.perf_counter()
    try:
        k = 0
        while (t := time.perf_counter() - t0) < args.seconds:
            PUMP.pump()
            cal.feed(t, src.axis_value())
            k += 1
            time.sleep(max(0.0, t0 + k * 0.01 - time.perf_counter()))
    finally:
        src.close()
    try:
        got = cal.result()
    except ValueError as exc:
        if args.json:
            print_json({"ok": False, "error": str(exc)})
        else:
            print(f"lrsim calibrate stick: not taken: {exc}")
        return 1
    if args.json:
        print_json({"ok": True, **got, "joystick": src.index, "name": src.name,
                    "guid": src.guid, "axis": src.axis})
        return 0
    print("put these lines into the lab config (a session measures its own at its start):")
    print("input:")
    for key in ("axis_min", "axis_centre", "axis_max"):
        print(f"  {key}: {got[key]:.5f}")
    return 0
