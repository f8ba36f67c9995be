"""The part of a run that identification may use when some of its samples are not finite
(a block missing from the file, a block of NaN that passes its checksum, ticks a damaged
block does not vouch for).

An ARX or pilot-model fit simulates the model from the first sample it is given, so one NaN
anywhere before the window would turn every simulated sample after it into NaN (VAF -inf),
and one inside the window would break the least squares. Instead the fit is given one
stretch of finite samples: the one that leaves the most of the measurement window, starting
``RUN_IN_S`` after a gap (the lags and the model's zero initial state need a run-in), and a
run with less than ``MIN_INTACT`` of its window left that way is refused with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: After a gap, the fit's first row is this long (and at least RUN_IN_MIN_TICKS) later.
RUN_IN_S = 1.0
RUN_IN_MIN_TICKS = 64
#: The least fraction of the measurement window that must be intact.
MIN_INTACT = 0.5


@dataclass(frozen=True)
class Span:
    """Samples lo..hi-1 go to the fit, rows from ``start`` (all absolute ticks). ``note``
    says what was left out (None: nothing); ``refused`` why the run cannot be used."""

    lo: int
    start: int
    hi: int
    note: str | None = None
    refused: str | None = None


def ranges_text(bad: np.ndarray) -> str:
    idx = np.flatnonzero(bad)
    cuts = np.flatnonzero(np.diff(idx) > 1)
    a = np.concatenate([[idx[0]], idx[cuts + 1]])
    b = np.concatenate([idx[cuts], [idx[-1]]])
    text = ", ".join(f"{x}..{y}" for x, y in list(zip(a, b))[:4])
    return text + (f" and {a.size - 4} more" if a.size > 4 else "")


def intact_span(signals: list[np.ndarray], start: int, rate_hz: float) -> Span:
    """The span of ``signals`` (equal lengths) that a fit whose window starts at ``start``
    may use (module docstring)."""
    n = min(s.shape[0] for s in signals)
    start = min(max(int(start), 0), n)
    good = np.ones(n, dtype=bool)
    for s in signals:
        good &= np.isfinite(s[:n])
    if good.all():
        return Span(0, start, n)
    window = n - start
    bad_text = ranges_text(~good)
    if window <= 0:
        return Span(0, start, n, refused=f"no measurement window (ticks {bad_text} "
                                         "are not finite)")
    run_in = max(RUN_IN_MIN_TICKS, math.ceil(RUN_IN_S * rate_hz))
    d = np.diff(np.concatenate([[0], good.astype(np.int8), [0]]))
    best = Span(0, start, start)
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        fs = max(start, int(a) + (run_in if a > 0 else 0))
        if b - fs > best.hi - best.start:
            best = Span(int(a), fs, int(b))
    used = max(best.hi - best.start, 0)
    if used < MIN_INTACT * window:
        return Span(best.lo, best.start, best.hi, refused=(
            f"ticks {bad_text} are not finite (missing or NaN): only {used} of the "
            f"{window} samples of the measurement window are intact in one stretch with "
            f"{run_in} ticks of run-in, fewer than {MIN_INTACT:.0%}: not identified"))
    return Span(best.lo, best.start, best.hi, note=(
        f"ticks {bad_text} are not finite (missing or NaN): identified over ticks "
        f"{best.start}..{best.hi - 1} ({used} of the {window} window samples), the model "
        f"simulated from tick {best.lo}"))
