"""A session at a glance: the runs table (run, kind, RMS, max, complete) and the learning
curve of the paper's Fig. 13 (RMS(e_y) and max|e_y| per run, measurement runs marked).

The numbers come from the run files themselves (over the measurement window), so a torn run
or a session whose sidecar was lost still shows; the sidecar adds kind, exclusions, status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from plant.errors import UsageError
from sessions.runfile import EXTENSION, RunFileError, read_run
from sessions.session import RUN_RE, read_sidecar


@dataclass
class Row:
    run: int
    file: str
    kind: str
    condition: str
    rms_ey_m: float
    max_ey_m: float
    ticks: int
    complete: bool
    excluded: bool
    note: str
    verdict: str = ""  # the run's timing verdict (ok, degraded, invalid; "" when unknown)
    warnings: list[str] = field(default_factory=list)  # what the reader found wrong


def session_rows(folder: str | Path) -> tuple[list[Row], dict]:
    """Rows for every run file in ``folder`` (sorted by run number) and the sidecar (or {})."""
    d = Path(folder)
    if not d.is_dir():
        raise UsageError(f"{d}: not a folder")
    side = read_sidecar(d) or {}
    by_run = {r.get("run"): r for r in side.get("runs", []) if isinstance(r, dict)}
    files = []
    for p in d.glob(f"*{EXTENSION}"):
        m = RUN_RE.fullmatch(p.name)
        files.append((int(m.group(3)) if m else None, p))
    if not files:
        raise UsageError(f"{d}: no {EXTENSION} run files here")
    unnumbered = sorted(p for n, p in files if n is None)
    numbered = sorted((n, p) for n, p in files if n is not None)
    start = max((n for n, _ in numbered), default=0)
    numbered += [(start + i + 1, p) for i, p in enumerate(unnumbered)]
    rows = []
    for num, p in numbered:
        entry = by_run.get(num, {})
        try:
            data = read_run(p)
        except RunFileError as exc:
            rows.append(Row(num, p.name, entry.get("kind", "?"), entry.get("condition") or "",
                            math.nan, math.nan, 0, False, bool(entry.get("excluded")), str(exc),
                            warnings=[str(exc)]))
            continue
        m = data.metrics()
        note = "" if data.complete else (
            (data.footer or {}).get("reason") or "torn (no footer)")
        if data.damaged:
            note = f"damaged: {data.notes[0]}" if data.notes else "damaged"
        rows.append(Row(
            num, p.name, entry.get("kind") or data.run.get("kind") or "run",
            entry.get("condition") or data.run.get("condition") or "",
            m["rms_ey_m"], m["max_ey_m"], data.n_ticks, data.complete,
            bool(entry.get("excluded")), note,
            ((data.footer or {}).get("timing") or {}).get("verdict") or entry.get("verdict")
            or "",
            [f"{p}: {n}" for n in data.notes],
        ))
    return rows, side


def format_table(rows: list[Row]) -> str:
    lines = [f"{'run':>4}  {'kind':<12} {'condition':<14} {'RMS(e_y) m':>10} "
             f"{'max|e_y| m':>10} {'ticks':>6}  {'timing':<9} complete"]
    for r in rows:
        flag = "yes" if r.complete else "NO"
        extra = ("  excluded" if r.excluded else "") + (f"  ({r.note})" if r.note else "")
        lines.append(f"{r.run:>4}  {r.kind:<12} {r.condition[:14]:<14} {r.rms_ey_m:>10.4f} "
                     f"{r.max_ey_m:>10.4f} {r.ticks:>6}  {r.verdict or '-':<9} {flag}{extra}")
    return "\n".join(lines)


#: The learning curve's PNG: 7 x 5.5 in at 100 dpi, 700 x 550 pixels.
CURVE_SIZE_IN = (7.0, 5.5)
CURVE_DPI = 100


def learning_curve_figure(rows: list[Row], title: str = ""):
    """Fig. 13 as a matplotlib figure (Agg; close it with ``plt.close``): RMS(e_y) and
    max|e_y| per run; training open, measurement filled, runs that did not complete (or
    were excluded) as crosses. Apart from saving, so a test can read what is plotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=CURVE_SIZE_IN)
    for ax, key, label in ((axes[0], "rms_ey_m", "RMS(e_y) [m]"),
                           (axes[1], "max_ey_m", "max|e_y| [m]")):
        good = [r for r in rows if r.complete and not r.excluded]
        ax.plot([r.run for r in good], [getattr(r, key) for r in good], "-", color="0.6",
                lw=1, zorder=1)
        for kind, style in (("training", dict(mfc="white", marker="o")),
                            ("measurement", dict(mfc="C0", marker="s"))):
            sel = [r for r in good if r.kind == kind]
            if not sel:  # no legend entry for runs that have not happened
                continue
            ax.plot([r.run for r in sel], [getattr(r, key) for r in sel], ls="none",
                    color="C0", label=kind, zorder=2, **style)
        other = [r for r in good if r.kind not in ("training", "measurement")]
        if other:
            ax.plot([r.run for r in other], [getattr(r, key) for r in other], "D",
                    color="C2", ls="none", label="run")
        bad = [r for r in rows if not r.complete or r.excluded]
        if bad:
            ax.plot([r.run for r in bad], [getattr(r, key) for r in bad], "x", color="C3",
                    ls="none", label="aborted / excluded")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.margins(x=0.05, y=0.15)
        ax.set_ylim(bottom=0)
    meas = [r.run for r in rows if r.kind == "measurement"]
    if meas:
        for ax in axes:
            ax.axvspan(min(meas) - 0.5, max(meas) + 0.5, color="C0", alpha=0.07, lw=0)
    # beside the plot, never over it: inside, it hid the newest runs' markers (top right)
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    from matplotlib.ticker import MaxNLocator

    axes[1].xaxis.set_major_locator(MaxNLocator(integer=True))  # runs are whole numbers
    axes[1].set_xlabel("run")
    axes[0].set_title(title or "learning curve")
    fig.tight_layout()
    return fig


def plot_learning_curve(rows: list[Row], out: str | Path, title: str = "") -> Path:
    """Save ``learning_curve_figure(rows, title)`` as a PNG at ``out`` (no checks: see
    ``write_learning_curve``)."""
    import matplotlib.pyplot as plt

    fig = learning_curve_figure(rows, title)
    out = Path(out)
    try:
        fig.savefig(out, dpi=CURVE_DPI, format="png")
    finally:
        plt.close(fig)
    return out


#: The learning curve's name in a session folder (``lrsim run --subject``, ``simulate-study``
#: and ``lrsim summary`` all write it there).
CURVE_PNG = "learning_curve.png"


def curve_path(plot: str | Path | None, folder: str | Path) -> Path:
    """Where ``summary --plot`` writes: ``folder/learning_curve.png`` by default, a folder's
    ``learning_curve.png``, a name without a suffix with ``.png`` added; any other suffix is
    refused (the file is a PNG, whatever its name says)."""
    if plot is None:
        return Path(folder) / CURVE_PNG
    if str(plot) == "":
        raise UsageError("--plot: an empty path")
    p = Path(plot)
    try:
        if p.is_dir():
            return p / CURVE_PNG
    except OSError as exc:  # a name too long
        raise UsageError(f"--plot {plot}: {exc.strerror or exc}") from None
    if p.suffix == "":
        return p.with_name(p.name + ".png")
    if p.suffix.lower() != ".png":
        raise UsageError(f"--plot {plot}: the learning curve is a PNG; name a .png file")
    return p


def write_learning_curve(rows: list[Row], out: str | Path, title: str = "", *,
                         force: bool = False) -> Path:
    """The learning curve at ``out`` under the rule of ``sessions.outputs``: it replaces an
    earlier learning curve, never a file lrsim did not write there (without ``force``) nor a
    run file; atomically (a viewer that reloads it never sees half a file)."""
    from sessions.outputs import Outputs

    out = Path(out)
    with Outputs("learning curve", force=force).file(out) as tmp:
        plot_learning_curve(rows, tmp, title)
    return out
