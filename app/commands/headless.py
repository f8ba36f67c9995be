"""``lrsim headless``: one run with a model pilot in the stick's place, for CI and sweeps."""

from __future__ import annotations

import argparse

from app.commands.common import (
    add_config_arg,
    add_motion_arg,
    config_from_args,
    motion_counts,
    print_json,
)

PILOTS = ("FB", "RFF", "LFF", "RLFF")


def _remnant_share():
    """A sink: var(remnant) / var(u) over the measurement window (SPEC §7), from the frame
    blocks (pairwise-merged means and sums of squares, so a long run keeps no samples)."""
    import numpy as np

    from app.loop import SinkBase
    from plant import channels as ch

    class RemnantShare(SinkBase):
        def start(self, run) -> None:
            self.k0 = run.timeline.measurement_start_tick
            self.n = 0
            self.mean = np.zeros(2)
            self.m2 = np.zeros(2)

        def on_block(self, k0: int, rows) -> None:
            x = rows[max(0, self.k0 - k0):][:, [ch.REMNANT, ch.U]]
            m = len(x)
            if m == 0:
                return
            mean = x.mean(axis=0)
            m2 = ((x - mean) ** 2).sum(axis=0)
            n = self.n + m
            d = mean - self.mean
            self.m2 = self.m2 + m2 + d * d * self.n * m / n
            self.mean = self.mean + d * m / n
            self.n = n

        def ratio(self) -> float:
            if self.n == 0 or self.m2[1] == 0.0:
                return float("nan")
            return float(self.m2[0] / self.m2[1])

    return RemnantShare()


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("headless", help="fly one run with a model pilot, no display")
    p.add_argument("--pilot", choices=PILOTS, default=None, help="pilot model (default RLFF)")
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
    p.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="with --realtime: SCHED_FIFO priority N for the loop (Linux, needs privilege)",
    )
    p.add_argument(
        "--record", metavar="PATH", default=None,
        help="record the run to this .lrrun file (never overwrites an existing file)",
    )
    add_motion_arg(p)
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from app.clock import SimClock, WallClock, timing_line
    from app.errors import UsageError
    from app.loop import run
    from pilot_models.model_pilot import ModelPilot

    if args.disturbance_std is not None and not (0.0 <= args.disturbance_std <= 90.0):
        raise UsageError(f"--disturbance-std {args.disturbance_std}: must be within 0..90 deg")
    if args.duration is not None and not (0.0 < args.duration <= 24 * 3600):
        raise UsageError(f"--duration {args.duration}: must be > 0 s and at most a day")
    cfg = config_from_args(
        args,
        **{
            "pilot.model": args.pilot,
            "disturbance.gain": args.disturbance_std,
            "remnant.enabled": args.remnant,
            "timing.duration_s": args.duration,
        },
    )
    source = ModelPilot(cfg)
    share = _remnant_share()
    sinks: list = [share]
    if args.motion is not None:
        from io_devices.motion import MotionPublisher

        sinks.append(MotionPublisher(args.motion or None, cfg))
    if args.record:
        from sessions.recorder import Recorder

        sinks.append(Recorder(args.record))
    rate = cfg.timing.rate_hz
    if args.realtime:
        from app.commands.run import warm_up
        from plant.helicopter import Plant

        plant = Plant.from_config(cfg)
        warm_up(plant, source)  # numba's cache loads before the clock starts
        clock = WallClock(rate, capacity=cfg.timing.ticks(), realtime_priority=args.rt_priority)
    else:
        plant, clock = None, SimClock(rate)
    outcome = run(cfg, clock, source, sinks, seed=args.seed, plant=plant)
    summary = {
        "pilot": source.model,
        "disturbance_std_deg": cfg.disturbance.gain,
        "disturbance_std_actual_deg": cfg.disturbance.gain * cfg.disturbance.unit_std_deg,
        "remnant": source.remnant,
        "remnant_intensity": cfg.remnant.intensity,
        "var_remnant_over_var_u": share.ratio(),
        "seed": args.seed,
        "duration_s": cfg.timing.duration_s,
        "ticks": outcome.ticks,
        "complete": outcome.complete,
        "rms_ey_m": outcome.metrics["rms_ey_m"],
        "max_ey_m": outcome.metrics["max_ey_m"],
        "measurement_window_s": [cfg.timing.measurement_start_s, cfg.timing.duration_s],
        "record": args.record,
    }
    if args.realtime:
        summary["timing"] = outcome.timing
    if args.motion is not None:
        summary["motion"] = motion_counts(outcome.timing)
    if args.json:
        print_json(summary)
    else:
        rem = "with remnant" if source.remnant else "no remnant"
        print(
            f"{source.model} pilot, disturbance {cfg.disturbance.gain:g} deg, {rem}, "
            f"seed {args.seed}: {outcome.ticks} ticks ({cfg.timing.duration_s:g} s)"
        )
        print(
            f"  RMS(e_y) = {summary['rms_ey_m']:.4f} m   max|e_y| = {summary['max_ey_m']:.4f} m"
            f"   (window {cfg.timing.measurement_start_s:g}-{cfg.timing.duration_s:g} s)"
        )
        if source.remnant:
            print(f"  var(remnant)/var(u) = {summary['var_remnant_over_var_u']:.4f} over the window"
                  f" (intensity {cfg.remnant.intensity:g} rad^2 s)")
        if args.realtime:
            print("  " + timing_line(outcome.timing))
    return 0 if outcome.complete else 1
