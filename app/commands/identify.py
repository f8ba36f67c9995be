"""``lrsim identify FILE...``: a two-input ARX model per run file (Eq. 18) with its VAF."""

from __future__ import annotations

import argparse


def _nk(text: str) -> tuple[int, int]:
    parts = text.split(",")
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NK or NK_FT,NK_EY") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or min(vals) < 0 or max(vals) > 500:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NK or NK_FT,NK_EY in 0..500")
    return vals[0], vals[1]


def _order(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number") from None
    if not 0 <= v <= 30:
        raise argparse.ArgumentTypeError(f"{v}: must be within 0..30")
    return v


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify",
        help="fit an ARX model (u from f_t and e_y) to each run file",
        description="Two-input ARX  A(q)u = B_ft(q) f_t(t-nk_ft) + B_ey(q) e_y(t-nk_ey), least "
        "squares over the measurement window; VAF (Eq. 22) of the model simulated from f_t "
        "and e_y. Without --nk the delays are searched (0..40 ticks): the best common delay, "
        "or a separate pair if it cuts the unexplained variance by 10 %%.",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=".lrrun run files")
    p.add_argument("--na", type=_order, default=4, help="order of A (default 4)")
    p.add_argument("--nb", type=_order, default=3, help="coefficients per B (default 3)")
    p.add_argument("--nk", type=_nk, default=None, metavar="NK_FT,NK_EY",
                   help="input delays in ticks (default: searched)")
    p.add_argument("--json", action="store_true", help="one JSON object as the last line")
    p.set_defaults(func=main)


def _lag(na: int, nb: int, nk: tuple[int, int] | None) -> int:
    from pilot_models.arx import NK_MAX, max_lag

    return max_lag(na, nb, nb, *((NK_MAX, NK_MAX) if nk is None else nk))


def identify_run(run, na: int, nb: int, nk: tuple[int, int] | None) -> dict:
    """The JSON row of one run (``sessions.report.RunSignals``)."""
    from pilot_models.arx import NK_MAX, ArxData, choose_delays, fit_arx
    from sessions.report import check_fit_length

    lag = _lag(na, nb, nk)
    check_fit_length(run, na + 2 * nb, lag)
    u, f_t, e_y, start, rows = run.fit_signals(lag)
    if nk is None:
        d = ArxData(u, f_t, e_y, start=start, na_max=na,
                    lags_ft=(0, NK_MAX + nb - 1), lags_ey=(0, NK_MAX + nb - 1),
                    dt=1.0 / run.rate_hz, rows=rows)
        m = choose_delays(d, na, nb).model
    else:
        m = fit_arx(u, f_t, e_y, na, nb, nk, start=start, dt=1.0 / run.rate_hz, rows=rows)
    return {
        "file": run.meta.get("path", run.name),
        "na": m.na, "nb": m.nb_ft, "nk_ft": m.nk_ft, "nk_ey": m.nk_ey,
        "a": m.a.tolist(), "b_ft": m.b_ft.tolist(), "b_ey": m.b_ey.tolist(),
        "stderr": m.stderr.tolist(), "vaf": m.vaf, "stable": m.stable,
        "n_samples": m.n_samples, "complete": run.complete,
        "fit_note": run.span(lag).note,
    }


def main(args: argparse.Namespace) -> int:
    import sys

    from app.commands.common import print_json
    from sessions.report import check_fit_length, load_run

    runs = [load_run(f) for f in args.files]  # every file checked before any fit
    for r in runs:
        check_fit_length(r, args.na + 2 * args.nb, _lag(args.na, args.nb, args.nk))
    for r in runs:
        for note in r.meta.get("notes", []):
            print(f"lrsim identify: warning: {r.meta.get('path', r.name)}: {note}",
                  file=sys.stderr)
        span = r.span(_lag(args.na, args.nb, args.nk))
        if span.note:
            print(f"lrsim identify: warning: {r.meta.get('path', r.name)}: {span.note}",
                  file=sys.stderr)
    rows = [identify_run(r, args.na, args.nb, args.nk) for r in runs]
    if args.json:
        print_json({"runs": rows})
        return 0
    print(f"ARX(n_a={args.na}, n_b={args.nb}), VAF of the simulated model (Eq. 22)")
    print(f"{'file':<40} {'nk_ft':>5} {'nk_ey':>5} {'VAF %':>8} {'stable':>6}")
    for r in rows:
        vaf = f"{r['vaf']:8.2f}" if r["vaf"] == r["vaf"] and abs(r["vaf"]) < 1e6 else "   -inf "
        note = "" if r["complete"] else "  (incomplete run)"
        print(f"{r['file'][-40:]:<40} {r['nk_ft']:>5} {r['nk_ey']:>5} {vaf} "
              f"{'yes' if r['stable'] else 'NO':>6}{note}")
    return 0
