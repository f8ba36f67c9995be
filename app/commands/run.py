"""``lrsim run``: what a subject flies. One run on the wall clock with the scene in a window,
the stick from a joystick (or keyboard, mouse, or a model pilot for checks), then the score;
``--record`` keeps it in a run file, ``--motion`` streams it to the motion bridge.
``lrsim run --subject ID`` flies a whole session instead (``app.lab_session``).

The command only turns its arguments into a ``RunSpec`` (``app.runs``) and prints the
result; a session's runs go through the same builder.
"""

from __future__ import annotations

import argparse

from app.commands.common import (
    add_config_arg,
    add_lsl_args,
    add_motion_arg,
    add_pilot_arg,
    add_rt_priority_arg,
    add_scene_arg,
    check_lsl_args,
    check_pilot,
    check_rt_priority,
    check_seed,
    config_from_args,
    screenshot_times,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="fly one lab run in a window (joystick, keyboard, mouse, model)")
    from sessions.sources import SOURCES, live_inputs

    p.add_argument(
        "--input", choices=live_inputs(), default=None,
        help="stick input (default joystick): " + "; ".join(
            f"{n}: {SOURCES.get(n).description}" for n in live_inputs()),
    )
    add_pilot_arg(p, "model pilot for --input model")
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
    add_scene_arg(p)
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
    add_lsl_args(p, "stream (for a whole session: the streams live from the first run to the last)")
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
    s.add_argument("--no-calibrate", action="store_true",
                   help="skip the stick's calibration at the start of a new session (move to "
                        "both stops, let go; stored in session.yaml, applied to its runs): "
                        "the config's input.axis_min/axis_centre/axis_max are used")
    add_rt_priority_arg(p)
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


def check_args(args: argparse.Namespace) -> None:
    """Refuse option combinations that cannot mean what the user wants (exit 2, one line)."""
    from app.errors import UsageError

    check_rt_priority(args.rt_priority)
    check_lsl_args(args)
    for opt in ("joystick", "axis"):
        n = getattr(args, opt)
        if n is not None and not 0 <= n <= 255:
            raise UsageError(f"--{opt} {n}: must be within 0..255 (lrsim devices lists them)")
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
    if args.seed is not None:
        check_seed(args.seed)
    cfg = config_from_args(
        args,
        **{
            "timing.duration_s": args.duration,
            "display.scene": args.scene,
        },
    )
    check_pilot(cfg, args.pilot)
    if args.pilot is not None:
        cfg = cfg.replace(**{"pilot.model": args.pilot})
    if args.subject is not None:
        from app.lab_session import run_session

        return run_session(args, cfg)
    return run_single(args, cfg)


def run_single(args: argparse.Namespace, cfg) -> int:
    """One run: (``--wait-start``), the run, the score; recorded and streamed if asked."""
    from app.runs import Rig, RunSpec, fly, make_source, print_summary, summary

    spec = RunSpec(
        cfg, input=args.input or "joystick", joystick=args.joystick, axis=args.axis,
        invert=args.invert, seed=0 if args.seed is None else args.seed, realtime=True,
        rt_priority=args.rt_priority, window=True, record=args.record, motion=args.motion,
        lsl=args.lsl, lsl_wait_s=args.lsl_wait,
        screenshots=args.screenshots,
        screenshot_times=screenshot_times(args.screenshot_at) if args.screenshots else (),
    )
    if args.record:  # before anything else: an existing file is refused and stays as is
        from sessions.recorder import check_new_recording

        check_new_recording(args.record)
    source = make_source(spec)  # a missing joystick must stop us before a window opens
    flown = False  # the loop closes the source of a run it flies; otherwise we do
    try:
        with Rig.open(cfg, motion=args.motion, lsl=args.lsl) as rig:
            if args.wait_start and not rig.window.wait_start():
                print("lrsim run: stopped by operator before the start")
                return 1
            flown = True
            outcome = fly(spec, rig, source=source)
    finally:
        if not flown:
            source.close()  # it stops listening to the window's events
    print_summary(spec, outcome, summary(spec, outcome), as_json=args.json)
    return 0 if outcome.complete else 1
