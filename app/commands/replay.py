"""``lrsim replay FILE``: fly a recorded run again (the same loop, a replay source).

``--verify`` re-simulates it headless and checks the physics bit for bit (exit 1 with the
first differing tick otherwise). Watching it in the scene needs the lab's display sink:
``display_sinks`` below is the one place to wire it.
"""

from __future__ import annotations

import argparse

from app.commands.common import print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="replay a recorded run; --verify re-simulates it")
    p.add_argument("file", metavar="FILE", help="a .lrrun file")
    p.add_argument(
        "--verify", action="store_true",
        help="re-simulate from the recorded stick (and the model pilot's seed) and check "
        "phi, y, e_y, f_t, f_d bit for bit; exit 1 with the first differing tick",
    )
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="playback speed, times real time (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


def display_sinks(args: argparse.Namespace, cfg) -> list:
    """The sinks that show a replay (scene with a time bar). The lab's display sink
    (app/display.py) plugs in here once merged; until then playback has nothing to show on."""
    from app.errors import UsageError

    raise UsageError(
        "replay in the scene needs the lab display (not in this build yet); use --verify"
    )


def main(args: argparse.Namespace) -> int:
    import sys

    from app.errors import UsageError
    from sessions.replay import PacedClock, replay_run, verify
    from sessions.runfile import read_run

    if not (0.01 <= args.speed <= 100.0):
        raise UsageError(f"--speed {args.speed}: must be within 0.01..100")
    if args.verify:
        res = verify(args.file)
        for note in res.notes:
            print(f"lrsim replay: warning: {args.file}: {note}", file=sys.stderr)
        if args.json:
            print_json(res.as_dict())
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
    data = read_run(args.file)
    for note in data.notes:
        print(f"lrsim replay: warning: {args.file}: {note}", file=sys.stderr)
    cfg = data.config
    sinks = display_sinks(args, cfg)
    outcome = replay_run(data, PacedClock(cfg.timing.rate_hz, speed=args.speed), sinks)
    if args.json:
        print_json({"ticks": outcome.ticks, "complete": outcome.complete,
                    "reason": outcome.reason, **outcome.metrics})
    return 0
