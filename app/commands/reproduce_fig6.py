"""``lrsim reproduce fig6``: max|e_y| of the four pilot models against the roll disturbance
level (the paper's Fig. 6), from the batch kernel, no remnant."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "Fig. 6: max|e_y| of FB, RFF, LFF, RLFF vs disturbance level (CSV + PNG)"
#: The paper's numbers at K_dphi = 4 deg (text of the Performance Simulations section).
PAPER_AT_4 = {"FB": 3.0, "RLFF": 0.26}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg, add_force_arg

    p.add_argument("--out", required=True, metavar="DIR", help="folder for fig6.csv, fig6.png")
    p.add_argument("--max", type=float, default=10.0, metavar="DEG", help="largest level (10)")
    p.add_argument("--step", type=float, default=0.5, metavar="DEG", help="level step (0.5)")
    p.add_argument("--no-plot", action="store_true", help="write the CSV only")
    add_force_arg(p)
    add_config_arg(p)


def sweep(cfg, levels, progress=None) -> dict[str, list[float]]:
    """max|e_y| (m) over the measurement window for each model and disturbance level."""
    from pilot_models.batch import metrics, simulate
    from pilot_models.config import pilot_sets

    table: dict[str, list[float]] = {m: [] for m in pilot_sets(cfg)}
    total = len(levels) * len(table)
    done = 0
    for level in levels:
        for m in table:
            frames = simulate(cfg, m, remnant=False, gain=level)
            table[m].append(metrics(frames, cfg)["max_ey_m"])
            done += 1
            if progress is not None:
                progress(done, total)
    return table


def _bar(done: int, total: int) -> None:
    if not sys.stderr.isatty() and done not in (1, total):
        return
    width = 30
    n = int(width * done / total)
    sys.stderr.write(f"\r  [{'#' * n}{'.' * (width - n)}] {done}/{total} runs")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def write_csv(path: Path, levels, table) -> None:
    lines = ["disturbance_std_deg," + ",".join(table)]
    for i, level in enumerate(levels):
        lines.append(f"{level:g}," + ",".join(f"{table[m][i]:.6f}" for m in table))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def plot(path: Path, levels, table) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    styles = {"FB": "o-", "RFF": "s--", "LFF": "^-.", "RLFF": "D-"}
    for m in table:  # Table 1's sets in the paper's styles, any other set plain
        ax.plot(levels, table[m], styles.get(m, ".-"), ms=3.5, lw=1.4, label=m)
    ax.plot(
        [4.0] * len(PAPER_AT_4),
        list(PAPER_AT_4.values()),
        "kx",
        ms=9,
        mew=2,
        label="paper, 4 deg",
    )
    ax.set_yscale("log")
    ax.set_xlabel("disturbance standard deviation $K_{d\\phi}$ [deg]")
    ax.set_ylabel("max $|e_y|$ [m]")
    ax.set_title("Tracking performance vs roll disturbance (cf. paper Fig. 6)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def default_levels(max_deg: float = 10.0, step_deg: float = 0.5) -> list[float]:
    n = int(round(max_deg / step_deg))
    return [round(i * step_deg, 10) for i in range(n + 1)]


def produce(cfg, out: Path, levels, with_plot: bool = True) -> tuple[dict, list[Path]]:
    """The sweep, fig6.csv and (with_plot) fig6.png in ``out``."""
    table = sweep(cfg, levels, _bar)
    files = [out / "fig6.csv"]
    write_csv(files[0], levels, table)
    if with_plot:
        files.append(out / "fig6.png")
        plot(files[-1], levels, table)
    return table, files


#: Disturbance levels of one sweep at most (the default is 180: 0.5 deg steps up to 90).
MAX_LEVELS = 1000


def main(args: argparse.Namespace) -> int:
    from app.commands.common import config_from_args, output_dir, staged
    from app.errors import UsageError

    if not (0.0 < args.step <= args.max <= 90.0):
        raise UsageError(f"--step {args.step} / --max {args.max}: need 0 < step <= max <= 90")
    if args.max / args.step > MAX_LEVELS:
        raise UsageError(f"--step {args.step:g}: {args.max / args.step:.3g} levels up to --max "
                         f"{args.max:g} is too many (at most {MAX_LEVELS}: --step >= "
                         f"{args.max / MAX_LEVELS:g})")
    out = output_dir(args.out)
    cfg = config_from_args(args)
    levels = default_levels(args.max, args.step)
    from pilot_models.config import pilot_sets

    print(f"Fig. 6: {len(levels)} disturbance levels x {len(pilot_sets(cfg))} models, "
          "no remnant", file=sys.stderr)
    table, files = staged(args, out, lambda d: produce(cfg, d, levels, not args.no_plot))
    report(levels, table, files)
    return 0


def report(levels, table, files: list[Path]) -> None:
    print("max|e_y| [m] over the measurement window")
    print(f"{'std [deg]':>9}  " + "  ".join(f"{m:>8}" for m in table))
    for i, level in enumerate(levels):
        print(f"{level:9.2f}  " + "  ".join(f"{table[m][i]:8.4f}" for m in table))
    if 4.0 in levels:
        i = levels.index(4.0)
        print(
            f"at 4 deg: FB {table['FB'][i]:.2f} m (paper 3.0), RLFF {table['RLFF'][i]:.3f} m "
            f"(paper 0.26-0.28)"
        )
    print(f"wrote {', '.join(f.name for f in files)} in {files[0].parent}")
