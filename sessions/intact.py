"""The part of a run that identification may use when some of its samples are not finite
(a block missing from the file, a block of NaN that passes its checksum, ticks a damaged
block does not vouch for).

A fit simulates the model from the first sample it is given, so one NaN anywhere before
the window would turn every simulated sample after it into NaN (VAF -inf), and one inside
the window would break the least squares. Instead the fit is given the stretches of finite
samples that reach into the measurement window, joined (``Span.join``): after each gap
the rows of the first ``run_in`` ticks (``RUN_IN_S``, at least the model's largest lag) are
left out of the fit and its VAF, so no regressor reaches across a seam and the simulated
model settles. The pilot-model fit, which simulates the whole loop, takes the one longest
stretch (``Span.longest``). A run with less than ``MIN_INTACT`` of its window left is
refused with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: After a gap, the rows of this long (and at least RUN_IN_MIN_TICKS and the largest lag)
#: are left out.
RUN_IN_S = 1.0
RUN_IN_MIN_TICKS = 80
#: The least fraction of the measurement window that must be left.
MIN_INTACT = 0.5


@dataclass(frozen=True)
class Span:
    """The stretches (lo, first row, hi) of a run that a fit uses, absolute ticks; ``note``
    says what was left out (None: nothing), ``refused`` why the run cannot be used."""

    pieces: tuple[tuple[int, int, int], ...]
    window: int
    note: str | None = None
    refused: str | None = None

    @property
    def used(self) -> int:
        return sum(max(hi - s, 0) for _, s, hi in self.pieces)

    def longest(self) -> tuple[int, int, int]:
        """The piece with the most rows (lo, first row, hi)."""
        return max(self.pieces, key=lambda p: p[2] - p[1])

    def join(self, *signals: np.ndarray) -> tuple[list[np.ndarray], int, np.ndarray | None]:
        """The signals of the pieces joined end to end, the first row of the fit in them,
        and which rows from there on the fit keeps (None: all)."""
        if len(self.pieces) == 1:
            lo, s, hi = self.pieces[0]
            return [x[lo:hi] for x in signals], s - lo, None
        out = [np.concatenate([x[lo:hi] for lo, _, hi in self.pieces]) for x in signals]
        keep = np.concatenate([np.arange(lo, hi) >= s for lo, s, hi in self.pieces])
        first = int(np.argmax(keep))
        return out, first, keep[first:]


def ranges_text(bad: np.ndarray) -> str:
    """'a..b, c..d' of the True runs of a mask, at most four shown."""
    idx = np.flatnonzero(bad)
    cuts = np.flatnonzero(np.diff(idx) > 1)
    a = np.concatenate([[idx[0]], idx[cuts + 1]])
    b = np.concatenate([idx[cuts], [idx[-1]]])
    text = ", ".join(f"{x}..{y}" for x, y in list(zip(a, b))[:4])
    return text + (f" and {a.size - 4} more" if a.size > 4 else "")


def intact_span(signals: list[np.ndarray], start: int, rate_hz: float, *,
                lag: int = 0, single: bool = False) -> Span:
    """The pieces of ``signals`` (equal lengths) that a fit whose window starts at ``start``
    and whose lags reach ``lag`` ticks back may use (module docstring); ``single``: only the
    longest one."""
    n = min(s.shape[0] for s in signals)
    start = min(max(int(start), 0), n)
    window = n - start
    good = np.ones(n, dtype=bool)
    for s in signals:
        good &= np.isfinite(s[:n])
    if good.all():
        return Span(((0, start, n),), window)
    bad_text = ranges_text(~good)
    if window <= 0:
        return Span(((0, start, n),), window,
                    refused=f"no measurement window (ticks {bad_text} are not finite)")
    run_in = max(RUN_IN_MIN_TICKS, math.ceil(RUN_IN_S * rate_hz), int(lag))
    d = np.diff(np.concatenate([[0], good.astype(np.int8), [0]]))
    pieces = []
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        s = max(start, int(a) + (run_in if a > 0 else 0))
        if b > s:
            pieces.append((int(a), s, int(b)))
    if single and pieces:
        pieces = [max(pieces, key=lambda p: p[2] - p[1])]
    span = Span(tuple(pieces) or ((start, start, start),), window)
    used = span.used
    rows = ", ".join(f"{s}..{hi - 1}" for _, s, hi in span.pieces if hi > s) or "none"
    if used < MIN_INTACT * window:
        return Span(span.pieces, window, refused=(
            f"ticks {bad_text} are not finite (missing or NaN): only {used} of the {window} "
            f"samples of the measurement window are left (ticks {rows}; {run_in} ticks of "
            f"run-in after a gap), fewer than {MIN_INTACT:.0%}: not identified"))
    return Span(span.pieces, window, note=(
        f"ticks {bad_text} are not finite (missing or NaN): identified over {used} of the "
        f"{window} window samples (ticks {rows}; {run_in} ticks of run-in after a gap)"))
