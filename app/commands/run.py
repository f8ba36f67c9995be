"""``lrsim run``: what a subject flies. One run on the wall clock with the scene in a window,
the stick from a joystick (or keyboard, mouse, or a model pilot for checks), then the score.

``fly_run`` is the reusable part: "fly one run with these settings" in an open window, so a
session runner can call it run after run with the same window (``open_window``).
"""

from __future__ import annotations

import argparse

from app.commands.common import add_config_arg, config_from_args, print_json

PILOTS = ("FB", "RFF", "LFF", "RLFF")
INPUTS = ("joystick", "keyboard", "mouse", "model")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="fly one lab run in a window (joystick, keyboard, mouse, model)")
    p.add_argument(
        "--input", choices=INPUTS, default="joystick", help="stick input (default joystick)"
    )
    p.add_argument("--pilot", choices=PILOTS, default=None, help="model pilot for --input model")
    p.add_argument(
        "--joystick", type=int, default=None, metavar="N", help="joystick index (default 0)"
    )
    p.add_argument("--axis", type=int, default=None, metavar="N", help="joystick axis (default 0)")
    p.add_argument(
        "--invert",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="invert the stick axis",
    )
    p.add_argument(
        "--duration", type=float, default=None, metavar="S", help="run length (default 60)"
    )
    p.add_argument(
        "--scene",
        choices=("outside", "schematic"),
        default=None,
        help="out-of-the-window view (default) or the schematic of Fig. 2",
    )
    p.add_argument("--seed", type=int, default=0, help="remnant seed for --input model")
    p.add_argument(
        "--wait-start", action="store_true", help='hold a "press the trigger" screen before the run'
    )
    p.add_argument(
        "--screenshots", metavar="DIR", default=None, help="save PNG frames of the scene into DIR"
    )
    p.add_argument(
        "--screenshot-at",
        metavar="S[,S...]",
        default="17",
        help="run times of the screenshots (default 17, mid-reposition)",
    )
    add_rt_priority_arg(p)
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


def add_rt_priority_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="run the loop under SCHED_FIFO priority N (1-99; Linux, needs CAP_SYS_NICE or "
        "an rtprio limit): ticks stay on time on a busy machine. Default 0: normal priority",
    )


def warm_up(plant, source, scene=None, canvas=None) -> None:
    """Run every compiled kernel and the first scene draw once before the clock starts, so
    loading numba's cache and the fonts does not make the first ticks late. The source is
    reset by the loop afterwards, so reading it here leaves no trace."""
    import numpy as np

    cur = plant.initial_frame()
    nxt = np.zeros_like(cur)
    plant.tick(0, cur, nxt, 0.0)
    if getattr(source, "kind", "") == "model":
        source.reset(0)
        source.read(cur)
    if scene is not None and canvas is not None:
        from scenes import overlay
        from scenes.state import SceneState

        for n in range(1, 6):
            overlay.draw_countdown(canvas, n)
        scene.draw(canvas, SceneState.from_frame(cur, 5))


def make_source(
    cfg,
    kind: str,
    *,
    pilot: str | None = None,
    joystick: int | None = None,
    axis: int | None = None,
    invert: bool | None = None,
):
    """The input source for ``--input``; a missing joystick is a ``UsageError`` (exit 2)."""
    if kind == "model":
        from pilot_models.model_pilot import ModelPilot

        return ModelPilot(cfg, model=pilot)
    if kind == "joystick":
        from io_devices.joystick import JoystickSource

        return JoystickSource(cfg, index=joystick, axis=axis, invert=invert)
    if kind == "keyboard":
        from io_devices.keyboard import KeyboardSource

        return KeyboardSource(cfg, invert=invert)
    if kind == "mouse":
        from io_devices.keyboard import MouseSource

        return MouseSource(cfg, invert=invert)
    raise ValueError(kind)


def open_window(cfg, title: str = "lrsim"):
    """The window a session keeps for all its runs."""
    from app.display import Window

    return Window(cfg, title)


def fly_run(
    cfg,
    source,
    window,
    *,
    sinks=(),
    scene=None,
    seed: int = 0,
    duration_s: float | None = None,
    meta: dict | None = None,
    screenshots: str | None = None,
    screenshot_times: tuple[float, ...] = (),
    show_score: bool = True,
    clock=None,
):
    """Fly one run in ``window`` on the wall clock: the display sink first, then ``sinks``
    (recorder, motion publisher, ...). Returns the loop's ``Outcome``; the display sink's
    screenshots are in ``outcome.timing['screenshots']``. Pass your own ``WallClock`` to
    keep its ``tick_times()`` (the same numbers as the frames' ``wall`` channel)."""
    from app.clock import WallClock
    from app.display import DisplaySink
    from app.loop import run
    from plant.helicopter import Plant
    from scenes import make_scene

    scene = scene or make_scene(cfg.display.scene, cfg, window.width, window.height)
    display = DisplaySink(
        window,
        scene,
        cfg,
        screenshots=screenshots,
        screenshot_times=screenshot_times,
        show_score=show_score,
    )
    plant = Plant.from_config(cfg)
    warm_up(plant, source, scene, window.canvas)
    clock = clock or WallClock(cfg.timing.rate_hz, capacity=cfg.timing.ticks(duration_s))
    outcome = run(
        cfg,
        clock,
        source,
        [display, *sinks],
        seed=seed,
        duration_s=duration_s,
        meta=meta,
        plant=plant,
    )
    outcome.timing["screenshots"] = list(display.saved)
    return outcome


def _times(text: str) -> tuple[float, ...]:
    from app.errors import UsageError

    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise UsageError(f"--screenshot-at {text!r}: give run times in s, e.g. 12,17.5") from None


def main(args: argparse.Namespace) -> int:
    from app.clock import timing_line
    from app.errors import UsageError

    if not (0 <= args.rt_priority <= 99):
        raise UsageError(f"--rt-priority {args.rt_priority}: must be within 0..99")
    if args.duration is not None and not (0.0 < args.duration <= 24 * 3600):
        raise UsageError(f"--duration {args.duration}: must be > 0 s and at most a day")
    if args.pilot and args.input != "model":
        raise UsageError("--pilot: only with --input model")
    cfg = config_from_args(
        args,
        **{
            "pilot.model": args.pilot,
            "timing.duration_s": args.duration,
            "display.scene": args.scene,
        },
    )
    shots = _times(args.screenshot_at) if args.screenshots else ()
    # The source first: a missing joystick must stop us before a window opens.
    source = make_source(
        cfg,
        args.input,
        pilot=args.pilot,
        joystick=args.joystick,
        axis=args.axis,
        invert=args.invert,
    )
    sinks: list = []  # a recorder, a motion publisher, ... go here (after the display)
    window = open_window(cfg)
    try:
        if args.wait_start and not window.wait_start():
            print("lrsim run: stopped by operator before the start")
            return 1
        from app.clock import WallClock

        clock = WallClock(
            cfg.timing.rate_hz, capacity=cfg.timing.ticks(), realtime_priority=args.rt_priority
        )
        outcome = fly_run(
            cfg,
            source,
            window,
            seed=args.seed,
            screenshots=args.screenshots,
            screenshot_times=shots,
            clock=clock,
            sinks=sinks,
        )
    finally:
        window.close()
    timing = outcome.timing
    summary = {
        "input": source.describe(),
        "ticks": outcome.ticks,
        "complete": outcome.complete,
        "reason": outcome.reason,
        **outcome.metrics,
        "timing": timing,
    }
    if args.json:
        print_json(summary)
    else:
        print(f"run {outcome.reason}: {outcome.ticks} ticks, input {args.input}")
        print(
            f"  RMS(e_y) = {outcome.metrics['rms_ey_m']:.4f} m   "
            f"max|e_y| = {outcome.metrics['max_ey_m']:.4f} m"
        )
        print("  " + timing_line(outcome.timing))
        for s in timing["screenshots"]:
            print(f"  screenshot {s}")
    return 0 if outcome.complete else 1
