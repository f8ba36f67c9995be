"""``lrsim latency-test``: a window that flashes a white patch in one corner on every joystick
button press or axis step (or a space/Enter press), for a photodiode or a high-speed camera
to measure the whole chain from the stick to the light on the screen.

How to measure (the paper's visual delay was about 40 ms):
1. Run ``lrsim latency-test`` on the lab's display, in the mode the runs use (fullscreen,
   ``display.vsync``); tape a photodiode over the patch's corner (``--corner``).
2. Record the stick's button (or the axis's electrical step) and the photodiode on one
   oscilloscope or DAQ; press the button a few dozen times.
3. The delay is the time from the button's edge to the photodiode's edge, median over the
   presses; the command also prints, per press, what it can see itself: the SDL event's age
   when the loop got it, and event -> flip return.
4. Enter the measured figure in the config as ``display.measured_latency_ms: 38.5`` (with
   ``display.measured_latency_note``: how, when): it then goes into the header of every run
   recorded with that config, beside the run's own ``input_to_flip`` figures.
"""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from app.commands.common import add_config_arg

    p = sub.add_parser(
        "latency-test",
        help="flash a patch on every stick button or axis step, for a photodiode",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--seconds", type=float, default=60.0, metavar="S",
                   help="stop after S seconds (default 60; Esc or Q stops it)")
    p.add_argument("--corner", choices=("top-left", "top-right", "bottom-left", "bottom-right"),
                   default="top-left", help="where the patch is (default top-left)")
    p.add_argument("--size", type=int, default=120, metavar="PX", help="patch size (120 px)")
    p.add_argument("--flash-ms", type=float, default=100.0, metavar="MS",
                   help="how long the patch stays white (default 100 ms)")
    p.add_argument("--step", type=float, default=0.5, metavar="A",
                   help="an axis change of at least A (of -1..1) counts as a step (0.5)")
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import statistics
    import time

    from app.commands.common import config_from_args, print_json
    from app.errors import UsageError
    from app.runs import open_window
    from io_devices.sdl import PUMP

    if not (0.0 < args.seconds <= 3600.0):
        raise UsageError(f"--seconds {args.seconds}: must be within 0..3600")
    if not (8 <= args.size <= 2000) or not (1.0 <= args.flash_ms <= 5000.0):
        raise UsageError("--size must be within 8..2000 px and --flash-ms within 1..5000")
    if not (0.0 < args.step <= 2.0):
        raise UsageError(f"--step {args.step}: must be within 0..2")
    cfg = config_from_args(args)
    window = open_window(cfg, "lrsim latency test")
    pg = window.pygame
    w, h, s = window.width, window.height, min(args.size, window.width, window.height)
    x = 0 if args.corner.endswith("left") else w - s
    y = 0 if args.corner.startswith("top") else h - s
    patch = pg.Rect(x, y, s, s)
    sticks = [pg.joystick.Joystick(i) for i in range(pg.joystick.get_count())]
    last_axis: dict[tuple[int, int], float] = {}
    flashes: list[dict] = []
    lit_until = 0.0
    end = time.perf_counter() + args.seconds
    stopped = "time"
    try:
        while time.perf_counter() < end:
            trigger = None
            for e in PUMP.pump():
                if e.type == pg.QUIT or (e.type == pg.KEYDOWN and e.key in (pg.K_ESCAPE,
                                                                              pg.K_q)):
                    stopped = "operator"
                    end = 0.0
                elif e.type == pg.JOYBUTTONDOWN:
                    trigger = trigger or ("button", e)
                elif e.type == pg.KEYDOWN and e.key in (pg.K_SPACE, pg.K_RETURN):
                    trigger = trigger or ("key", e)
                elif e.type == pg.JOYAXISMOTION:
                    key = (getattr(e, "instance_id", getattr(e, "joy", 0)), e.axis)
                    before = last_axis.get(key)
                    last_axis[key] = e.value
                    if before is not None and abs(e.value - before) >= args.step:
                        trigger = trigger or ("axis step", e)
            now = time.perf_counter()
            if trigger is not None:
                lit_until = now + args.flash_ms * 1e-3
            window.surface.fill((0, 0, 0))
            if now < lit_until:
                window.surface.fill((255, 255, 255), patch)
            window.flip()
            if trigger is not None:
                done = time.perf_counter()
                ev = trigger[1]
                # SDL stamps events in ms of SDL_GetTicks; pygame.time.get_ticks is the same
                age = pg.time.get_ticks() - ev.timestamp if hasattr(ev, "timestamp") else None
                flashes.append({"what": trigger[0], "event_age_ms": age,
                                "to_flip_ms": 1e3 * (done - now)})
                print(f"  {trigger[0]:>9}: seen {age if age is not None else '?'} ms after "
                      f"SDL stamped it, flip returned {1e3 * (done - now):.2f} ms later",
                      flush=True)
            time.sleep(0.001)
    finally:
        window.close()
        del sticks
    to_flip = [f["to_flip_ms"] for f in flashes]
    res = {
        "flashes": len(flashes), "stopped": stopped, "corner": args.corner,
        "vsync": window.vsync, "window": [w, h],
        "to_flip_median_ms": statistics.median(to_flip) if to_flip else None,
        "measured_latency_ms": cfg.display.measured_latency_ms,
        "events": flashes,
    }
    if args.json:
        print_json(res)
    else:
        print(f"{len(flashes)} flashes; event -> flip median "
              f"{res['to_flip_median_ms'] if to_flip else float('nan'):.2f} ms (the photodiode "
              "measures the rest of the chain: enter its figure as "
              "display.measured_latency_ms)")
    return 0
