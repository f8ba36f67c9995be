"""``lrsim devices``: the joysticks SDL sees, and their live axes, for checking a stick before
a subject arrives."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("devices", help="list joysticks; --watch shows live axis values")
    p.add_argument(
        "--watch",
        nargs="?",
        type=float,
        const=10.0,
        default=None,
        metavar="S",
        help="show live axis and button values for S seconds (default 10; Ctrl-C ends)",
    )
    p.add_argument(
        "--virtual",
        action="store_true",
        help="attach an SDL virtual joystick first (a demo: its axis 0 sweeps)",
    )
    p.add_argument("--json", action="store_true", help="print the list as one JSON object")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import math
    import sys
    import time

    from app.commands.common import print_json
    from io_devices.joystick import list_joysticks
    from io_devices.sdl import PUMP, init_pygame

    pygame = init_pygame()
    vj = None
    if args.virtual:
        from io_devices.sdl_virtual import VirtualJoystick

        vj = VirtualJoystick(axes=2, buttons=2)
        PUMP.pump()
    try:
        sticks = list_joysticks()
        if args.json:
            print_json({"joysticks": sticks})
        elif not sticks:
            print("no joysticks found (SDL sees none; is the stick plugged in?)")
        for d in [] if args.json else sticks:
            print(
                f"joystick {d['index']}: {d['name']}  axes {d['axes']}  buttons {d['buttons']}"
                f"  hats {d['hats']}  guid {d['guid']}"
            )
        if args.watch is None or not sticks:
            return 0
        joys = [pygame.joystick.Joystick(d["index"]) for d in sticks]
        t0 = time.perf_counter()
        tty = sys.stdout.isatty()
        try:
            while time.perf_counter() - t0 < args.watch:
                t = time.perf_counter() - t0
                if vj is not None and vj.attached:
                    vj.set_axis(0, math.sin(2 * math.pi * 0.5 * t))
                PUMP.pump()
                parts = []
                for j in joys:
                    axes = " ".join(f"{j.get_axis(a):+.3f}" for a in range(j.get_numaxes()))
                    btn = "".join(str(int(j.get_button(b))) for b in range(j.get_numbuttons()))
                    parts.append(f"[{j.get_instance_id()}] axes {axes} buttons {btn or '-'}")
                line = f"{t:5.1f} s  " + "  ".join(parts)
                print(("\r" + line) if tty else line, end="" if tty else "\n", flush=True)
                time.sleep(0.05 if tty else 0.5)
        except KeyboardInterrupt:
            pass
        if tty:
            print()
        return 0
    finally:
        if vj is not None:
            vj.detach()
