"""Issue 13, "Must show": a fuzz test over the CLI's numeric options and the config YAML.

Hypothesis draws the numbers from bounded ranges that include the extremes (NaN, +-inf,
negative, zero, huge, subnormal, 2^63 and 10^20) and short durations, so that a legal case
finishes in seconds. Every case is a real ``lrsim`` process under a timeout and a 3 GB
address-space cap (tests/hostile/limited.py): a hang or a blow-up fails it. It must end in
exit 0, or exit 2 with at most two lines on stderr, never a traceback. Exit 1 is allowed for
one outcome only: a run that diverged (a 90 deg disturbance saturates the stick) says
"diverged".

CI runs 4 examples of each test (and the issue's 4 config cases), derandomised (the same
cases every time: a failure reproduces); ``LRSIM_FUZZ_EXAMPLES=200`` runs that many random
ones."""

from __future__ import annotations

import math
import os

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from limited import lrsim

from app.config import load_config, to_dict

_N = os.environ.get("LRSIM_FUZZ_EXAMPLES")
settings.register_profile(
    "hostile", max_examples=int(_N) if _N else 4, deadline=None, derandomize=_N is None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    database=None,
)
FUZZ = settings.get_profile("hostile")
#: One case's limit: a legal case is a short run (~2 s with the process's start).
CASE_S = 60.0

EXTREMES = [math.nan, math.inf, -math.inf, -1.0, 0.0, -0.0, 5e-324, 1e-300, 1e9, 1e308,
            -1e308, float(2**63), 1e20, 86401.0]


def extremes_or(lo: float, hi: float) -> st.SearchStrategy[float]:
    """The extremes, or a float within [lo, hi] (the range where a case is legal and short)."""
    return st.one_of(st.sampled_from(EXTREMES), st.floats(lo, hi))


def num(x: float | int) -> str:
    """A number as a person types it on the command line (nan, inf, 1e+308, ...)."""
    return repr(x)


def check(r, what: str) -> None:
    assert "Traceback" not in r.stderr, f"{what}\n{r.stderr[-3000:]}"
    if r.code == 2:
        assert 1 <= len(r.err_lines) <= 2, f"{what}: exit 2 with\n{r.stderr}"
    elif r.code == 1:
        assert "diverged" in r.stdout + r.stderr, f"{what}: exit 1\n{r.stdout}\n{r.stderr}"
    else:
        assert r.code == 0, f"{what}: exit {r.code}\n{r.stderr[-3000:]}"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    rec = tmp_path_factory.mktemp("fuzz") / "r.lrrun"
    made = lrsim("headless", "--duration", "1", "--record", str(rec), timeout=CASE_S)
    assert made.code == 0, made.stderr
    return rec


ints = st.one_of(st.sampled_from([-1, 0, 1, 99, 100, 2**31, 2**63, 10**20, -(2**63)]),
                 st.integers(-1000, 1000))

headless = st.tuples(
    st.just("headless"),
    st.lists(st.sampled_from(["--duration", "--seed", "--rt-priority", "--disturbance-std"]),
             min_size=1, max_size=4, unique=True),
).flatmap(lambda t: st.tuples(st.just(t[0]), st.tuples(*[{
    "--duration": extremes_or(0.05, 3.0),
    # both sides of the seed's range 0..2**64-1 (outside it: exit 2, one line)
    "--seed": st.one_of(st.sampled_from([0, -1, 2**63, 2**64 - 1, 2**64]),
                        st.integers(-(2**65), 2**65)),
    "--rt-priority": ints,  # not with --realtime: a legal priority then flies in real time
    "--disturbance-std": extremes_or(0.0, 90.0),
}[o].map(lambda v, o=o: (o, v)) for o in t[1]])))

fig6 = st.tuples(st.just("reproduce fig6"), st.tuples(
    extremes_or(0.25, 10.0).map(lambda v: ("--step", v)),
    extremes_or(0.1, 5.0).map(lambda v: ("--max", v)),
))

bench = st.tuples(st.just("bench core"), st.one_of(
    # never both legal: a legal bench core measures for a minute
    st.tuples(st.integers(-2**40, 2**40).filter(lambda n: not 1 <= n <= 12)
              .map(lambda v: ("--pade", v)), ints.map(lambda v: ("--repeats", v))),
    st.tuples(st.integers(1, 12).map(lambda v: ("--pade", v)),
              ints.filter(lambda n: not 1 <= n <= 1000).map(lambda v: ("--repeats", v))),
))

replay = st.tuples(st.just("replay"), st.tuples(
    extremes_or(10.0, 100.0).map(lambda v: ("--speed", v)),
))


@FUZZ
@given(case=st.one_of(headless, fig6, bench, replay))
def test_numeric_options(case, tmp_path_factory, recording):
    command, options = case
    args = command.split()
    if command == "replay":
        args.append(str(recording))
    if command == "reproduce fig6":
        args += ["--no-plot", "--out", str(tmp_path_factory.mktemp("fig6"))]
    if command == "bench core":
        args.append("--no-startup")
    if command == "headless" and not any(o == "--duration" for o, _ in options):
        args += ["--duration", "0.5"]
    for opt, value in options:
        args.append(f"{opt}={num(value)}")  # "=": a negative value is not taken for an option
    r = lrsim(*args, timeout=CASE_S)
    check(r, "lrsim " + " ".join(args))


def _numeric_keys() -> list[str]:
    """Every number of the packaged config, as a dotted key (lists left out)."""
    out = []

    def walk(node, prefix: str) -> None:
        for k, v in node.items():
            key = f"{prefix}{k}"
            if isinstance(v, dict):
                walk(v, key + ".")
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                out.append(key)

    walk(to_dict(load_config()), "")
    return out


KEYS = _numeric_keys()
#: Keys that set a run's length: drawn short, or extreme (a legal day-long run is not a test).
SHORT = {"timing.duration_s": (0.05, 8.0), "timing.measurement_start_s": (0.0, 3.0)}
config_value = st.one_of(
    st.sampled_from(EXTREMES + [2**63, 10**20, -(10**20), 1, 2, 1000]),
    st.floats(-1e3, 1e3),
    st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
)


@st.composite
def assignments(draw) -> list[tuple[str, float | int]]:
    """One to three numeric keys of the config, each with a drawn value."""
    keys = draw(st.lists(st.sampled_from(KEYS), min_size=1, max_size=3, unique=True))
    out = []
    for key in keys:
        lo_hi = SHORT.get(key)
        out.append((key, draw(extremes_or(*lo_hi) if lo_hi else config_value)))
    return out


@FUZZ
@given(values=assignments())
# the cases, always among those tried (they took > 3 GB or a traceback before)
@example(values=[("timing.rate_hz", 1.0e9)])
@example(values=[("timing.rate_hz", 1.0e300)])
@example(values=[("timing.rate_hz", 333.3)])
@example(values=[("pilot.K_e_phi", 1000)])
def test_config_numbers(values, tmp_path_factory):
    tree: dict = {}
    for key, value in values:
        node = tree
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    f = tmp_path_factory.mktemp("cfg") / "c.yaml"
    f.write_text(yaml.safe_dump(tree))
    args = ["headless", "--config", str(f), "--json"]
    if "timing.duration_s" not in tree.get("timing", {}):
        args += ["--duration", "2"]
    r = lrsim(*args, timeout=CASE_S)
    check(r, f"lrsim {' '.join(args)} with {f.read_text()!r}")
