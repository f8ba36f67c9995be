"""``lrsim replay FILE``: fly a recorded run again (the same loop, a replay source).

Watching: the scene in the lab's window with a time bar (elapsed / total, onsets, e_y), on
the wall clock at real time or ``--speed X``; ``--motion`` also re-streams the motion cues
to a bridge from the same loop. Esc or closing the window stops it (exit 0).
``--verify`` re-simulates it headless and checks the physics bit for bit (exit 1 with the
first differing tick otherwise).

The physics (plant, task, disturbance, timeline) is always the recorded configuration; the
``display`` and ``motion`` sections are this lab's (defaults + ``--config``): the window,
the scene and the bridge to stream to belong to where the replay is watched.
"""

from __future__ import annotations

import argparse

from app.commands import common


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="replay a recorded run in the scene; --verify re-simulates")
    p.add_argument("file", metavar="FILE", help="a .lrrun file")
    p.add_argument(
        "--verify", action="store_true",
        help="re-simulate from the recorded stick (and the model pilot's seed) and check "
        "phi, y, e_y, f_t, f_d bit for bit; exit 1 with the first differing tick",
    )
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="playback speed, times real time (0.01..100, default 1)")
    common.add_scene_arg(p)
    p.add_argument(
        "--screenshots", metavar="DIR", default=None, help="save PNG frames of the scene into DIR"
    )
    p.add_argument(
        "--screenshot-at", metavar="S[,S...]", default="17",
        help="run times of the screenshots (default 17)",
    )
    common.add_motion_arg(p, "re-stream the motion cues")
    common.add_lsl_args(p, "re-stream")
    common.add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


def _verify(args: argparse.Namespace) -> int:
    import sys

    from app.runs import verify

    res = verify(args.file)
    for note in res.notes:
        print(f"lrsim replay: warning: {args.file}: {note}", file=sys.stderr)
    if args.json:
        common.print_json(res.as_dict())
    elif res.ok:
        print(f"{args.file}: verified, {res.ticks} ticks bit-identical "
              f"({' and '.join(res.modes)} re-simulation)")
    elif res.first is not None:
        f = res.first
        print(f"{args.file}: DIFFERS at tick {f.tick}, channel "
              f"{f.channel}: recorded {f.recorded!r}, re-simulated {f.replayed!r} "
              f"({f.mode} re-simulation)")
    else:
        print(f"{args.file}: NOT verified ({'; '.join(res.notes)})")
    return 0 if res.ok else 1


def main(args: argparse.Namespace) -> int:
    import sys

    from app.errors import UsageError
    from app.runs import (
        CLEAN_REPLAY_ENDINGS,
        RunSpec,
        fly,
        print_summary,
        summary,
        watch_config,
    )
    from sessions.runfile import read_run

    if not (0.01 <= args.speed <= 100.0):
        raise UsageError(f"--speed {args.speed}: must be within 0.01..100")
    lsl_wait = common.check_lsl_args(args)
    if args.verify:
        if args.lsl:
            raise UsageError("--lsl: not with --verify (verifying re-simulates headless)")
        if args.motion is not None:
            raise UsageError("--motion: not with --verify (verifying re-simulates headless)")
        return _verify(args)
    local = common.config_from_args(args, **{"display.scene": args.scene})
    shots = common.screenshot_times(args.screenshot_at) if args.screenshots else ()
    data = read_run(args.file)
    for note in data.notes:
        print(f"lrsim replay: warning: {args.file}: {note}", file=sys.stderr)
    if data.n_ticks == 0:
        raise UsageError(f"{args.file}: no ticks on disk to replay")
    spec = RunSpec(
        watch_config(data, local), input="replay", replay=data, realtime=True,
        speed=args.speed, window=True, time_bar=True, motion=args.motion, lsl=args.lsl,
        lsl_wait_s=lsl_wait,
        screenshots=args.screenshots, screenshot_times=shots,
        title=f"lrsim replay {args.file}",
    )
    if args.motion is not None and args.speed != 1.0:
        print(f"lrsim replay: note: at x{args.speed:g} the cues change {args.speed:g} times "
              "as fast as in the run; the bridge's limits shape the platform's motion",
              file=sys.stderr)
    outcome = fly(spec)
    print_summary(spec, outcome, summary(spec, outcome), as_json=args.json)
    return 0 if outcome.reason in CLEAN_REPLAY_ENDINGS else 1
