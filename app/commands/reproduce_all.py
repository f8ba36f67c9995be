"""``lrsim reproduce all``: every simulation figure of the paper (Figs. 1, 6, 8, 9, 12) into
one folder, each as its own target writes it, and ``index.md``: what was written, by which
command, with the figures' key numbers. Figs. 8 and 9 share one choice of ARX orders."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "Figs. 1, 6, 8, 9, 12 into one folder, with an index of what was written"
INDEX = "index.md"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg, add_force_arg

    p.add_argument("--out", required=True, metavar="DIR", help="folder for every figure")
    p.add_argument("--runs", type=int, default=20,
                   help="Fig. 9: runs per model with remnant, seeds 0..N-1 (default 20)")
    p.add_argument("--na", type=int, default=None,
                   help="Figs. 8-9: ARX order of A for every model (default: per model)")
    p.add_argument("--nb", type=int, default=None,
                   help="Figs. 8-9: ARX coefficients per B for every model (with --na)")
    p.add_argument("--no-plot", action="store_true", help="write the CSVs only")
    add_force_arg(p)
    add_config_arg(p)


def _section(title: str, command: str, files: list[Path], lines: list[str]) -> list[str]:
    out = [f"## {title}", "", f"`{command}`", ""]
    out += [f"- {x}" for x in lines]
    out += [""] + [f"- [{f.name}]({f.name})" for f in files] + [""]
    return out


def main(args: argparse.Namespace) -> int:
    from app.commands import reproduce_fig1 as fig1
    from app.commands import reproduce_fig6 as fig6
    from app.commands import reproduce_fig8 as fig8
    from app.commands import reproduce_fig9 as fig9
    from app.commands import reproduce_fig12 as fig12
    from app.commands.common import config_from_args, output_dir, staged
    from app.errors import UsageError
    from sessions.outputs import Outputs

    if not 1 <= args.runs <= 200:
        raise UsageError(f"--runs {args.runs}: must be within 1..200")
    out = output_dir(args.out)
    cfg = config_from_args(args)
    plot = not args.no_plot
    common = (f" --config {args.config}" if args.config else "") + (
        " --no-plot" if args.no_plot else "")
    index = ["# lrsim reproduce all", "",
             f"The paper's simulation figures from lrsim's models (config: "
             f"{args.config or 'the packaged defaults'}; {cfg.timing.rate_hz:g} Hz, "
             f"K_dphi = {cfg.disturbance.gain:g} deg).", ""]

    res1, files = staged(args, out, lambda d: fig1.produce(cfg, d, plot))
    fig1.report(res1, files, cfg)
    index += _section("Fig. 1: target position, velocity, acceleration",
                      f"lrsim reproduce fig1 --out DIR{common}", files,
                      [f"peak position {res1['peak_position_m']:.2f} m, peak velocity "
                       f"{res1['peak_velocity_m_s']:.2f} m/s = {res1['peak_velocity_kt']:.1f} kt"])

    from pilot_models.config import pilot_sets as table_sets

    levels = fig6.default_levels()
    print(f"Fig. 6: {len(levels)} disturbance levels x {len(table_sets(cfg))} models, "
          "no remnant", file=sys.stderr)
    table, files = staged(args, out, lambda d: fig6.produce(cfg, d, levels, plot))
    fig6.report(levels, table, files)
    at4 = ["at 4 deg: max|e_y| " + ", ".join(f"{m} {table[m][levels.index(4.0)]:.3f} m"
                                              for m in table)] if 4.0 in levels else []
    index += _section("Fig. 6: max|e_y| vs roll disturbance level, no remnant",
                      f"lrsim reproduce fig6 --out DIR{common}", files, at4)

    orders = fig8.resolve_orders(args, cfg)
    given = f" --na {args.na} --nb {args.nb}" if args.na is not None else ""
    for mod, remnant, stem, runs in ((fig8, False, "fig8", 1), (fig9, True, "fig9", args.runs)):
        ns = argparse.Namespace(out=str(out), runs=runs, no_plot=args.no_plot,
                                config=args.config, na=args.na, nb=args.nb, force=args.force)
        res, files = fig8.produce(ns, remnant, stem, mod.TITLE, orders)
        lines = []
        for m, d in res["models"].items():
            lines.append(f"{m}: ARX({d['na']},{d['nb']}), mean VAF {d['vaf_mean']:.2f} %, "
                         f"{d['max_db']:.2f} dB / {d['max_deg']:.2f} deg from Eq. 19 over "
                         f"{fig8.BAND[0]}-{fig8.BAND[1]} rad/s: "
                         + ("follows" if d["follows"] else d["note"]))
        what = "without remnant" if not remnant else f"with remnant, {runs} runs per model"
        index += _section(f"Fig. {stem[3:]}: ARX Y_ft+ey vs Eq. 19, {what}",
                          f"lrsim reproduce {stem} --out DIR{common}{given}"
                          + (f" --runs {runs}" if remnant and runs != 20 else ""),
                          files, lines)

    res12, files = staged(args, out, lambda d: fig12.produce(cfg, d, plot))
    fig12.report(res12, files, cfg)
    index += _section("Fig. 12: roll disturbance time history and spectrum",
                      f"lrsim reproduce fig12 --out DIR{common}", files,
                      [f"std over one period {res12['std_window_deg']:.3f} deg"])

    Outputs("reproduced figure", force=args.force).write_text(out / INDEX, "\n".join(index))
    print(f"wrote {out / INDEX}")
    return 0
