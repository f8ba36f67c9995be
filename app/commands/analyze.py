"""``lrsim analyze DIR --out OUT``: the paper's analysis (Figs. 13-18) of a folder of runs as a
self-contained HTML page plus JSON and CSV of every plotted number."""

from __future__ import annotations

import argparse

from app.commands.common import add_config_arg
from app.commands.identify import _nk, _order


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze",
        help="HTML report of a session: Figs. 13-18 of the paper from the run files",
        description="Measurement runs come from session.yaml (run kinds) if the folder has "
        "one, else every complete run. The ARX order is chosen by the paper's rule unless "
        "--na/--nb are given; delays per run by the delay rule unless --nk is given.",
    )
    p.add_argument("folder", metavar="DIR", help="session folder (or any folder of .lrrun)")
    p.add_argument("--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--na", type=_order, default=None, help="fix n_a (default: order rule)")
    p.add_argument("--nb", type=_order, default=None, help="fix n_b (default: order rule)")
    p.add_argument("--nk", type=_nk, default=None, metavar="NK_FT,NK_EY",
                   help="input delays in ticks for every run (default: searched per run)")
    p.add_argument("--max-order", type=_order, default=8,
                   help="order search over n_a, n_b = 1..N (default 8)")
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from app.commands.common import config_from_args, print_json
    from app.errors import UsageError
    from sessions.report import analyze_runs, load_folder, write_report

    if (args.na is None) != (args.nb is None):
        raise UsageError("--na and --nb go together (or leave both to the order rule)")
    if args.max_order < 1:
        raise UsageError("--max-order must be at least 1")
    runs = load_folder(args.folder)
    res = analyze_runs(runs, config_from_args(args), na=args.na, nb=args.nb, nk=args.nk,
                       orders=range(1, args.max_order + 1))
    paths = write_report(res, args.out, title=f"lrsim analysis of {args.folder}")
    summary = {
        "runs": len(res["runs"]),
        "measurement_runs": len(res["measurement_runs"]),
        "order": res.get("order", {}).get("chosen"),
        "vaf_mean": res.get("vaf_mean"),
        "files": {k: str(v) for k, v in paths.items()},
    }
    if args.json:
        print_json(summary)
    else:
        print(f"{summary['runs']} runs, {summary['measurement_runs']} measurement runs")
        if summary["order"]:
            print(f"ARX n_a={summary['order']['na']} n_b={summary['order']['nb']}, "
                  f"mean VAF {summary['vaf_mean']:.1f} %")
        print(f"report: {paths['html']}")
    return 0
