"""``lrsim headless``: one run with a model pilot in the stick's place, for CI and sweeps."""

from __future__ import annotations

import argparse

from app.commands import common


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("headless", help="fly one run with a model pilot, no display")
    common.add_pilot_arg(p)
    p.add_argument(
        "--disturbance-std",
        type=float,
        metavar="DEG",
        default=None,
        help="roll disturbance level K_dphi in degrees, the paper's 'standard deviation' "
        "(default 4; the true standard deviation is 0.9986 times this)",
    )
    p.add_argument(
        "--remnant",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="add the pilot remnant of Eq. 20 (default on)",
    )
    p.add_argument("--seed", type=int, default=0, help="remnant seed (default 0)")
    p.add_argument(
        "--duration", type=float, default=None, metavar="S", help="run length (default 60)"
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="pace the run on the wall clock at the tick rate (as the lab does), not as fast as "
        "possible; prints the tick timing",
    )
    common.add_rt_priority_arg(p, "with --realtime: ")
    p.add_argument(
        "--record", metavar="PATH", default=None,
        help="record the run to this .lrrun file (never overwrites an existing file)",
    )
    common.add_motion_arg(p)
    common.add_lsl_args(p)
    common.add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from app.errors import UsageError
    from app.runs import RunSpec, fly, print_summary, summary

    if args.disturbance_std is not None and not (0.0 <= args.disturbance_std <= 90.0):
        raise UsageError(f"--disturbance-std {args.disturbance_std}: must be within 0..90 deg")
    if args.duration is not None and not (0.0 < args.duration <= 24 * 3600):
        raise UsageError(f"--duration {args.duration}: must be > 0 s and at most a day")
    common.check_rt_priority(args.rt_priority)
    lsl_wait = common.check_lsl_args(args)
    cfg = common.config_from_args(
        args,
        **{
            "disturbance.gain": args.disturbance_std,
            "remnant.enabled": args.remnant,
            "timing.duration_s": args.duration,
        },
    )
    common.check_seed(args.seed)
    common.check_pilot(cfg, args.pilot)
    if args.pilot is not None:
        cfg = cfg.replace(**{"pilot.model": args.pilot})
    spec = RunSpec(cfg, input="model", seed=args.seed, realtime=args.realtime,
                   rt_priority=args.rt_priority if args.realtime else None, record=args.record,
                   motion=args.motion, lsl=args.lsl, lsl_wait_s=lsl_wait)
    outcome = fly(spec)
    print_summary(spec, outcome, summary(spec, outcome), as_json=args.json)
    return 0 if outcome.complete else 1
