"""``lrsim export FILE --to {csv,mat,npz} --out PATH``: a run file for other tools."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from sessions.export import FORMATS

    p = sub.add_parser("export", help="export a run file to CSV, MATLAB .mat or NumPy .npz")
    p.add_argument("file", metavar="FILE", help="a .lrrun file (a torn one exports what it holds)")
    p.add_argument("--to", required=True, choices=FORMATS.names(),
                   help="output format: " + "; ".join(
                       f"{n} ({f.description})" for n, f in FORMATS.items()))
    p.add_argument("--out", required=True, metavar="PATH", help="output file")
    p.add_argument("--force", action="store_true", help="overwrite PATH if it exists")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import sys

    from sessions.export import export
    from sessions.runfile import read_run

    data = read_run(args.file)
    if not data.complete:
        print(f"lrsim export: warning: {args.file}: incomplete run, exporting the "
              f"{data.n_ticks} ticks on disk", file=sys.stderr)
    for note in data.notes:
        print(f"lrsim export: warning: {args.file}: {note}", file=sys.stderr)
    out = export(data, args.to, args.out, force=args.force)
    print(f"{out}: {data.n_ticks} ticks, {len(data.channels)} channels ({args.to})")
    return 0
