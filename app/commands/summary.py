"""``lrsim summary DIR``: a session's runs table and its learning curve (Fig. 13)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("summary", help="runs table and learning curve of a session folder")
    p.add_argument("dir", metavar="DIR", help="a session folder (DATA/sub-ID/ses-NN)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="where to save the learning curve (default DIR/learning_curve.png; in a "
                   "folder: its learning_curve.png; .png is added to a name without a suffix)")
    p.add_argument("--no-plot", action="store_true", help="print the table only")
    p.add_argument("--force", action="store_true",
                   help="replace a file at the plot's path that is not lrsim's learning curve")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import dataclasses
    import sys

    from app.commands.common import print_json
    from sessions.summary import curve_path, format_table, session_rows, write_learning_curve

    rows, side = session_rows(args.dir)
    target = None if args.no_plot else curve_path(args.plot, args.dir)
    for r in rows:
        for w in r.warnings:
            print(f"lrsim summary: warning: {w}", file=sys.stderr)
    head = ""
    if side:
        head = (f"subject {side.get('subject')}, session {side.get('session')}, "
                f"status {side.get('status')}")
        print(head)
    print(format_table(rows))
    png = None
    if not args.no_plot:
        png = write_learning_curve(rows, target, title=head, force=args.force)
        print(f"learning curve: {png}")
    if args.json:
        print_json({"session": {k: side.get(k) for k in ("subject", "session", "status")},
                    "runs": [dataclasses.asdict(r) for r in rows],
                    "plot": str(png) if png else None})
    return 0
