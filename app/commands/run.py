"""``lrsim run``: what a subject flies. One run on the wall clock with the scene in a window,
the stick from a joystick (or keyboard, mouse, or a model pilot for checks), then the score;
``--record`` keeps it in a run file, ``--motion`` streams it to the motion bridge.
``lrsim run --subject ID`` flies a whole session instead (``app.lab_session``).

``fly_run`` is the reusable part: "fly one run with these settings" in an open window, so a
session runner can call it run after run with the same window (``open_window``).
"""

from __future__ import annotations

import argparse

from app.commands.common import add_config_arg, add_motion_arg, config_from_args, print_json

PILOTS = ("FB", "RFF", "LFF", "RLFF")
INPUTS = ("joystick", "keyboard", "mouse", "model")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="fly one lab run in a window (joystick, keyboard, mouse, model)")
    p.add_argument(
        "--input", choices=INPUTS, default=None, help="stick input (default joystick)"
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
    p.add_argument(
        "--seed", type=int, default=None, help="remnant seed for --input model (default 0)"
    )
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
    p.add_argument(
        "--record",
        metavar="PATH",
        default=None,
        help="record the run to this .lrrun file (an existing file is refused, never overwritten)",
    )
    add_motion_arg(p, "stream motion cues (one stream for a whole session)")
    s = p.add_argument_group(
        "session",
        "with --subject: a whole session of a subject (protocol: training until the plateau, "
        "then the measurement runs); one window, a trigger screen before every run; keys on "
        "the trigger and score screens: P pause, R repeat the last run, Q/Esc end the session "
        "(saved), Y/N confirm the plateau; Esc during a run stops that run. The same command "
        "resumes an interrupted session at the next run",
    )
    s.add_argument("--subject", metavar="ID", default=None,
                   help="pseudonymous subject code (1-16 letters/digits, never a name)")
    s.add_argument("--protocol", metavar="FILE", default=None,
                   help="protocol YAML (conditions, training rule, measurement runs)")
    s.add_argument("--data", metavar="DIR", default=None,
                   help="data folder (default ./data): DIR/sub-ID/ses-NN/")
    s.add_argument("--session", type=int, metavar="N", default=None,
                   help="session number (default: resume the latest unfinished, else the next)")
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
    before_display=(),
):
    """Fly one run in ``window`` on the wall clock: ``before_display`` (the motion publisher:
    its cue leaves before the frame is drawn), the display sink, then ``sinks`` (recorder).
    Returns the loop's ``Outcome``; the display sink's screenshots are in
    ``outcome.timing['screenshots']``. Pass your own ``WallClock`` to keep its
    ``tick_times()`` (the same numbers as the frames' ``wall`` channel)."""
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
        [*before_display, display, *sinks],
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


def check_args(args: argparse.Namespace) -> None:
    """Refuse option combinations that cannot mean what the user wants (exit 2, one line)."""
    from app.errors import UsageError

    if not (0 <= args.rt_priority <= 99):
        raise UsageError(f"--rt-priority {args.rt_priority}: must be within 0..99")
    if args.duration is not None and not (0.0 < args.duration <= 24 * 3600):
        raise UsageError(f"--duration {args.duration}: must be > 0 s and at most a day")
    if args.subject is None:
        for opt in ("protocol", "data", "session"):
            if getattr(args, opt) is not None:
                raise UsageError(f"--{opt}: only with --subject (a session)")
        if args.pilot and (args.input or "joystick") != "model":
            raise UsageError("--pilot: only with --input model")
        return
    if args.record:
        raise UsageError(
            "--record: a session names its own run files (DATA/sub-ID/ses-NN/...); "
            "use --record without --subject for a single run"
        )
    for opt in ("input", "pilot", "scene", "seed", "screenshots"):
        if getattr(args, opt) is not None:
            raise UsageError(
                f"--{opt}: not with --subject; the protocol's conditions choose input, pilot "
                "and scene, and the session numbers the seeds"
            )


def main(args: argparse.Namespace) -> int:
    check_args(args)
    cfg = config_from_args(
        args,
        **{
            "pilot.model": args.pilot,
            "timing.duration_s": args.duration,
            "display.scene": args.scene,
        },
    )
    if args.subject is not None:
        from app.lab_session import run_session

        return run_session(args, cfg)
    return run_single(args, cfg)


def run_single(args: argparse.Namespace, cfg) -> int:
    """One run: (``--wait-start``), the run, the score; recorded and streamed if asked."""
    from app.clock import WallClock, timing_line

    kind = args.input or "joystick"
    seed = 0 if args.seed is None else args.seed
    shots = _times(args.screenshot_at) if args.screenshots else ()
    sinks: list = []
    if args.record:
        # Before anything else: an existing file is refused at once (exit 2) and stays as is.
        from sessions.recorder import Recorder

        meta = {"input": kind, "pilot": cfg.pilot.model if kind == "model" else None,
                "seed": seed}
        sinks.append(Recorder(args.record, meta))
    # The source next: a missing joystick must stop us before a window opens.
    source = make_source(
        cfg,
        kind,
        pilot=args.pilot,
        joystick=args.joystick,
        axis=args.axis,
        invert=args.invert,
    )
    window = motion = None
    flown = False  # the loop closes the source of a run it flies; otherwise we do
    try:
        motion = open_motion(args, cfg)
        window = open_window(cfg)
        if args.wait_start and not window.wait_start():
            print("lrsim run: stopped by operator before the start")
            return 1
        clock = WallClock(
            cfg.timing.rate_hz, capacity=cfg.timing.ticks(), realtime_priority=args.rt_priority
        )
        outcome = fly_run(
            cfg,
            source,
            window,
            seed=seed,
            screenshots=args.screenshots,
            screenshot_times=shots,
            clock=clock,
            sinks=sinks,
            before_display=[motion] if motion is not None else [],
        )
        flown = True
    finally:
        if not flown:
            source.close()  # it stops listening to the window's events
        if window is not None:
            window.close()
        if motion is not None:
            motion.shutdown()
    timing = outcome.timing
    summary = {
        "input": source.describe(),
        "ticks": outcome.ticks,
        "complete": outcome.complete,
        "reason": outcome.reason,
        **outcome.metrics,
        "record": args.record,
        "timing": timing,
    }
    if args.json:
        print_json(summary)
    else:
        print(f"run {outcome.reason}: {outcome.ticks} ticks, input {kind}")
        print(
            f"  RMS(e_y) = {outcome.metrics['rms_ey_m']:.4f} m   "
            f"max|e_y| = {outcome.metrics['max_ey_m']:.4f} m"
        )
        print("  " + timing_line(outcome.timing))
        if args.record:
            print(f"  recorded to {args.record}")
        if motion is not None:
            print(f"  motion: {timing.get('motion_sent')} messages sent, "
                  f"{timing.get('motion_dropped')} dropped, bridge "
                  f"{'connected' if timing.get('motion_connected') else 'NOT connected'}")
        for s in timing["screenshots"]:
            print(f"  screenshot {s}")
    return 0 if outcome.complete else 1


def open_motion(args: argparse.Namespace, cfg):
    """The motion stream of ``--motion`` (None without it): one persistent stream for all the
    runs of this command, ``shutdown()`` at the end."""
    if args.motion is None:
        return None
    from io_devices.motion import MotionPublisher

    return MotionPublisher(args.motion or None, cfg, persistent=True)
