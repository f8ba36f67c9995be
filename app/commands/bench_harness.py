"""The one harness behind ``lrsim bench TARGET`` (the registry of the benches is
``app/commands/bench.py``).

A bench module defines ``BENCH = Bench(...)``: its help line, its own options, how many
repeats it takes by default and a ``measure(args) -> Report`` that says what is measured (its
:class:`Case` list, the named alternative among them) and what it prints besides. The harness
owns everything they share: ``--repeats`` (checked, one-line error) and ``--json``, running the
cases interleaved within every repeat (so the measured case and its alternative see the same
machine load), medians and spreads, the ratios against the alternative measured in the same
run, the printed table and the JSON line.

Nothing heavy is imported here: ``lrsim --help`` builds every bench's parser.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Case:
    """One thing measured. ``fn(i)`` is called once per repeat (``i`` the repeat, -1 for the
    warm-up). ``timed``: the harness times the call (metric ``"s"``, seconds) and keeps what it
    returned in :attr:`Result.last`; otherwise ``fn`` returns its own figures, seconds as a
    number or a dict ``{metric: value}``. ``count`` fixes the number of samples whatever
    ``--repeats`` says (a 0.4 ms fit wants 301, a 2 s alternative one). ``inner`` (timed
    cases): back-to-back calls a sample, their mean, for a sub-millisecond kernel whose first
    call after another case pays for cold caches that a sweep of it does not."""

    key: str
    label: str
    fn: Callable[[int], Any]
    timed: bool = True
    warmup: bool = False
    count: int | None = None
    inner: int = 1


@dataclass(frozen=True)
class Ratio:
    """``num`` against ``den`` (case keys) on one metric, both measured in the same run: the
    ratio of their medians, or with ``paired`` the median of the per-repeat ratios; with
    ``change`` it is shown and stored as a percent change. ``key`` is where the JSON line
    carries it (a tuple for a nested key)."""

    num: str
    den: str
    label: str
    key: str | tuple[str, ...] | None = None
    metric: str = "s"
    paired: bool = False
    change: bool = False
    fmt: str = ".0f"

    def text(self, value: float) -> str:
        if self.change:
            return f"{self.label} {value:+.1f} %"
        return f"{self.label} {value:{self.fmt}}x"


@dataclass(frozen=True)
class Column:
    """A table column: the median of ``metric``, shown through ``f`` (from the base unit, e.g.
    seconds to ms) with format ``fmt``."""

    header: str
    metric: str = "s"
    fmt: str = ".3f"
    f: Callable[[float], float] = lambda v: v


class Result:
    """The samples of some cases, repeat by repeat."""

    def __init__(self, cases: Sequence[Case]) -> None:
        self.cases = {c.key: c for c in cases}
        self.samples: dict[str, dict[str, list[float]]] = {c.key: {} for c in cases}
        self.last: dict[str, Any] = {}

    def add(self, key: str, metrics: Mapping[str, float]) -> None:
        for m, v in metrics.items():
            self.samples[key].setdefault(m, []).append(v)

    def values(self, key: str, metric: str = "s") -> list[float]:
        return self.samples[key][metric]

    def count(self, key: str) -> int:
        return max((len(v) for v in self.samples[key].values()), default=0)

    def median(self, key: str, metric: str = "s") -> float:
        return float(statistics.median(self.values(key, metric)))

    def medians(self, key: str) -> dict[str, float]:
        return {m: float(statistics.median(v)) for m, v in self.samples[key].items()}

    def spread(self) -> dict[str, dict[str, list[float]]]:
        """``{case: {metric: [min, max]}}`` over the repeats."""
        return {
            k: {m: [min(v), max(v)] for m, v in ms.items()} for k, ms in self.samples.items()
        }

    def mad_pct(self, key: str, metric: str = "s") -> float:
        """Median absolute deviation in % of the median (NaN with one sample or median 0)."""
        v = self.values(key, metric)
        med = statistics.median(v)
        if len(v) < 2 or not med:
            return float("nan")
        return 100.0 * statistics.median(abs(x - med) for x in v) / abs(med)

    def ratio(self, r: Ratio) -> float:
        if r.paired:
            pairs = zip(self.values(r.num, r.metric), self.values(r.den, r.metric))
            x = statistics.median(_div(a, b) for a, b in pairs)
        else:
            x = _div(self.median(r.num, r.metric), self.median(r.den, r.metric))
        return 100.0 * (x - 1.0) if r.change else x


def _div(a: float, b: float) -> float:
    return a / b if b else float("nan")


def seconds(fn: Callable[[], Any]) -> float:
    """Wall time of one call (for a case that scales its own time)."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def per_call(fn: Callable[[int, Any], Any], arg: Any, ticks: int, batch: int = 200) -> float:
    """Seconds one call of a per-tick function costs: ``fn(k, arg)`` for ``ticks`` ticks in
    batches, the median over the batches of their mean (a preempted batch does not count)."""
    meds = []
    k = 0
    for _ in range(max(1, ticks // batch)):
        t0 = time.perf_counter_ns()
        for _ in range(batch):
            fn(k, arg)
            k += 1
        meds.append((time.perf_counter_ns() - t0) / batch)
    return statistics.median(meds) * 1e-9


def measure(cases: Sequence[Case], repeats: int, alternate: bool = False) -> Result:
    """Every case's warm-up, then ``repeats`` rounds, each running every case once (the ones
    with a ``count`` until they have it); with ``alternate`` every other round runs them in
    reverse order (A B, B A, ...)."""
    res = Result(cases)
    for c in cases:
        if c.warmup:
            c.fn(-1)
    want = {c.key: c.count or repeats for c in cases}
    for i in range(max(want.values(), default=0)):
        for c in cases[::-1] if alternate and i % 2 else cases:
            if i >= want[c.key]:
                continue
            if c.timed:
                t0 = time.perf_counter()
                for _ in range(c.inner):
                    out = c.fn(i)
                res.add(c.key, {"s": (time.perf_counter() - t0) / c.inner})
                res.last[c.key] = out
            else:
                out = c.fn(i)
                res.add(c.key, out if isinstance(out, Mapping) else {"s": float(out)})
    return res


@dataclass
class Table:
    """Rows of cases (all of ``result``'s unless ``rows``), their medians by column, the
    number of samples, the spread of ``spread`` (median absolute deviation, % of the median),
    below them the ratios, all from the same run, then the ``notes`` lines."""

    title: str
    result: Result
    columns: Sequence[Column]
    rows: Sequence[str] | None = None
    first: str = ""
    ratios: Sequence[Ratio] = ()
    spread: str | None = "s"
    ratios_title: str = "ratios, same run"
    notes: Sequence[str] = ()

    def lines(self) -> list[str]:
        res = self.result
        keys = list(self.rows or res.cases)
        head = [c.header for c in self.columns] + ["n"] + (["MAD %"] if self.spread else [])
        cells = []
        for k in keys:
            row = [format(c.f(res.median(k, c.metric)), c.fmt) for c in self.columns]
            row.append(str(res.count(k)))
            if self.spread:
                mad = res.mad_pct(k, self.spread)
                row.append("-" if mad != mad else f"{mad:.1f}")
            cells.append(row)
        labels = [res.cases[k].label for k in keys]
        w = max(len(self.first), *(len(s) for s in labels))
        widths = [max(len(h), *(len(r[j]) for r in cells)) for j, h in enumerate(head)]

        def line(first: str, row: list[str]) -> str:
            return f"  {first:<{w}}  " + "  ".join(s.rjust(n) for s, n in zip(row, widths))

        out = [self.title] if self.title else []
        out.append(line(self.first, head))
        out += [line(label, row) for label, row in zip(labels, cells)]
        if self.ratios:
            out.append(f"  {self.ratios_title}: " + ", ".join(
                r.text(res.ratio(r)) for r in self.ratios))
        return out + list(self.notes)


@dataclass
class Report:
    """What a bench measured: its tables, lines printed after them all, and its JSON keys
    (the harness adds the ratios that name a key, ``repeats`` and ``spread``)."""

    tables: list[Table]
    notes: list[str] = field(default_factory=list)
    json: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Bench:
    """One bench: its help line, ``measure(args) -> Report``, its own options and the
    default (and upper bound) of ``--repeats``; ``aliases`` are older names of that option."""

    help: str
    measure: Callable[[argparse.Namespace], Report]
    options: Callable[[argparse.ArgumentParser], None] | None = None
    repeats: int = 3
    max_repeats: int | None = None
    repeats_help: str = "repeats of every case, interleaved"
    aliases: tuple[str, ...] = ()


def add_arguments(p: argparse.ArgumentParser, spec: Bench) -> None:
    """The common options around the bench's own."""
    p.add_argument(
        "--repeats", *spec.aliases, dest="repeats", type=int, default=spec.repeats,
        metavar="N", help=f"{spec.repeats_help} (default {spec.repeats})",
    )
    if spec.options is not None:
        spec.options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def check_repeats(spec: Bench, n: int) -> None:
    from app.errors import UsageError

    if spec.max_repeats is not None and not 1 <= n <= spec.max_repeats:
        raise UsageError(f"--repeats {n}: must be within 1..{spec.max_repeats}")
    cap = max(1000, 10 * spec.repeats)  # a bench of 10^9 repeats is a typo, not a measure
    if not 1 <= n <= cap:
        raise UsageError(f"--repeats {n}: must be within 1..{cap}")


def run(spec: Bench, args: argparse.Namespace) -> int:
    """``lrsim bench TARGET``: check the repeats, measure, print the tables, the notes and
    (``--json``) the JSON line."""
    from app.commands.common import print_json

    check_repeats(spec, args.repeats)
    report = spec.measure(args)
    for t in report.tables:
        print("\n".join(t.lines()))
    for note in report.notes:
        print(note)
    if args.json:
        out = dict(report.json)
        for t in report.tables:
            for r in t.ratios:
                if r.key is not None:
                    _put(out, r.key, t.result.ratio(r))
        out.setdefault("repeats", args.repeats)
        spread: dict = {}
        for res in {id(t.result): t.result for t in report.tables}.values():
            if spread.keys() & res.cases.keys():
                raise ValueError(f"case keys used twice: {spread.keys() & res.cases.keys()}")
            spread.update(res.spread())
        out["spread"] = spread
        print_json(out)
    return 0


def _put(d: dict, key: str | tuple[str, ...], value: float) -> None:
    *path, last = (key,) if isinstance(key, str) else key
    for k in path:
        d = d.setdefault(k, {})
    d[last] = value


def missing(module: str, package: str, what: str) -> bool:
    """True, with one line on stderr saying what is skipped and how to install it, when the
    optional ``package`` (imported as ``module``, from the ``bench`` extra) is missing."""
    import importlib

    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        print(f"{package} is not installed, so {what} is skipped: pip install 'lrsim[bench]'",
              file=sys.stderr)
        return True
    return False
