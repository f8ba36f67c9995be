"""``lrsim calibrate remnant``: the white noise's intensity for which var(n)/var(u) over the
measurement window is 15 % averaged over the four models (SPEC §7,
``pilot_models.remnant.calibrate``)."""

from __future__ import annotations

import argparse

HELP = "remnant.intensity for var(n)/var(u) = 15 %% over the four models (SPEC §7)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg
    from pilot_models.remnant import CALIBRATION_SEEDS, TARGET_RATIO

    p.add_argument("--seeds", type=int, default=CALIBRATION_SEEDS,
                   help=f"runs per model, seeds 0..N-1 (default {CALIBRATION_SEEDS})")
    p.add_argument("--target", type=float, default=TARGET_RATIO,
                   help="wanted mean var(n)/var(u) (default 0.15)")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    add_config_arg(p)


def main(args: argparse.Namespace) -> int:
    from app.commands.common import config_from_args, print_json
    from app.errors import UsageError
    from pilot_models.remnant import calibrate, mean_ratio, ratios

    if not 1 <= args.seeds <= 1000 or not 0.0 < args.target < 1.0:
        raise UsageError("--seeds must be within 1..1000 and --target within (0, 1)")
    cfg = config_from_args(args)
    cal = calibrate(cfg, range(args.seeds), args.target)
    if args.json:
        print_json(cal.to_dict())
        return 0
    before = mean_ratio(ratios(cfg, range(args.seeds)))
    print(f"remnant calibration at {cal.rate_hz:g} Hz, K_dphi = {cal.disturbance_gain:g} deg, "
          f"{cal.seeds} runs per model ({cal.evaluations} evaluations)")
    print(f"  configured intensity {cfg.remnant.intensity:.6g} rad^2 s: mean var(n)/var(u) "
          f"= {before:.4f}")
    print(f"  calibrated intensity {cal.intensity:.6g} rad^2 s: mean var(n)/var(u) = "
          f"{cal.mean_ratio:.4f}")
    print("  per model: " + ", ".join(f"{m} {v:.4f}" for m, v in cal.per_model.items()))
    print(f"put remnant.intensity: {cal.intensity:.4g} into app/default.yaml")
    return 0
