"""``lrsim bench``: the registry builds every TARGET, the harness (interleaved repeats,
medians, same-run ratios, ``--repeats`` checked), the cheapest bench end to end, and
python-control as an optional extra that a headless run never imports."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from app.cli import build_parser, main
from app.commands import bench_harness as h
from app.commands.bench import REGISTRY, benches


def test_every_registered_bench_has_help_and_parses_help(capsys):
    specs = benches()
    assert list(specs) == list(REGISTRY)  # every module of the registry is in this build
    for name, spec in specs.items():
        assert spec.help.strip() and spec.repeats >= 1
        with pytest.raises(SystemExit) as exc:
            build_parser().parse_args(["bench", name, "--help"])
        assert exc.value.code == 0
        out = capsys.readouterr().out
        assert spec.help.split()[0] in out and "--repeats" in out and "--json" in out
    with pytest.raises(SystemExit):
        build_parser().parse_args(["bench", "--help"])
    listing = capsys.readouterr().out
    assert all(name in listing for name in specs)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_repeats_below_one_is_one_line_and_exit_2(name, capsys):
    assert main(["bench", name, "--repeats", "0", "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and len(cap.err.strip().splitlines()) == 1
    assert "--repeats 0" in cap.err


def test_measure_interleaves_cases_within_every_repeat():
    calls = []

    def case(key, value, **kw):
        def fn(i):
            calls.append((key, i))
            return {"x": value(i)}
        return h.Case(key, key, fn, timed=False, **kw)

    res = h.measure([case("a", lambda i: 2.0 * (i + 1)), case("b", lambda i: 1.0 * (i + 1)),
                     case("c", lambda i: 5.0, count=1, warmup=True)], 3, alternate=True)
    assert calls == [("c", -1), ("a", 0), ("b", 0), ("c", 0), ("b", 1), ("a", 1),
                     ("a", 2), ("b", 2)]
    assert res.count("a") == 3 and res.count("c") == 1
    assert res.median("a", "x") == 4.0 and res.spread()["a"] == {"x": [2.0, 6.0]}
    assert res.ratio(h.Ratio("a", "b", "a vs b", metric="x")) == 2.0
    assert res.ratio(h.Ratio("a", "b", "", metric="x", paired=True, change=True)) == 100.0
    inner = []
    timed = h.measure([h.Case("t", "t", lambda i: inner.append(i) or i, inner=3)], 2)
    assert inner == [0, 0, 0, 1, 1, 1]  # back-to-back calls, one sample (their mean)
    assert timed.count("t") == 2 and timed.last["t"] == 1 and timed.median("t") >= 0


def core_json(capsys) -> tuple[dict, str]:
    assert main(["bench", "core", "--repeats", "1", "--no-startup", "--json"]) == 0
    cap = capsys.readouterr()
    return json.loads(cap.out.strip().splitlines()[-1]), cap.err


def test_cheapest_bench_reports_finite_medians_and_same_run_ratios(capsys):
    from threadpoolctl import threadpool_info

    def threads() -> dict:
        return {i["filepath"]: i["num_threads"] for i in threadpool_info()}

    before = threads()
    res, _ = core_json(capsys)
    assert res["blas_threads"] == os.environ.get("OPENBLAS_NUM_THREADS", "1")
    after = threads()
    assert {k: after[k] for k in before} == before  # held to one only while measuring
    keys = {"loop_ms", "batch_ms", "batch_cold_ms", "python_control_ms",
            "python_control_build_ms", "ratio_batch_vs_python_control",
            "ratio_batch_cold_vs_python_control", "loop_us_per_tick", "batch_us_per_tick",
            "max_ey_loop", "max_ey_python_control", "repeats", "spread"}
    assert keys <= set(res) and "headless_wall_s" not in res and res["repeats"] == 1
    for k in keys - {"repeats", "spread"}:
        assert math.isfinite(res[k]) and res[k] > 0, k
    assert res["ratio_batch_vs_python_control"] == pytest.approx(
        res["python_control_ms"] / res["batch_ms"])
    assert res["spread"]["loop"]["s"][0] == pytest.approx(res["loop_ms"] / 1e3)
    assert res["max_ey_python_control"] == pytest.approx(res["max_ey_loop"], rel=0.01)


def test_core_without_python_control_skips_only_that_comparison(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # import control -> ModuleNotFoundError
    res, err = core_json(capsys)
    assert err.strip().splitlines() == [
        "python-control is not installed, so the comparison with it is skipped: "
        "pip install 'lrsim[bench]'"
    ]
    assert not any("python_control" in k for k in res)
    assert math.isfinite(res["batch_ms"]) and math.isfinite(res["loop_ms"])


def test_a_headless_run_never_imports_python_control():
    code = (
        "import sys\n"
        "from app.cli import main\n"
        "rc = main(['headless', '--duration', '2', '--json'])\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'control'))\n"
        "sys.exit(rc)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert json.loads(lines[-2])["ticks"] == 200 and lines[-1] == "[]"


def test_bench_lab_flies_real_runs_beside_hogs_it_stops(capsys):
    """``lrsim bench lab``: a real-time run and its --rt-priority 0 alternative, each a real
    ``lrsim run`` beside two CPU-bound processes that it starts and stops; every run's
    timing and verdict in the JSON, the issue's targets beside them (no timed assertion:
    whether they are met depends on this machine)."""
    from app.commands.bench_lab import Hogs

    with Hogs(1.0) as hogs:
        assert all(p.poll() is None for p in hogs.procs) and len(hogs.procs) == 2
    assert all(p.returncode is not None for p in hogs.procs)
    rc = main(["bench", "lab", "--seconds", "1", "--no-xvfb", "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and set(out["runs"]) == {"rt", "normal"}
    rt, normal = out["runs"]["rt"][0], out["runs"]["normal"][0]
    assert rt["timing"]["ticks_timed"] == normal["timing"]["ticks_timed"] == 100
    assert normal["timing"]["priority"] == "normal"
    assert rt["timing"]["priority"] in ("SCHED_FIFO 10", "normal (real-time priority refused)")
    assert {rt["verdict"], normal["verdict"]} <= {"ok", "degraded", "invalid"}
    assert out["targets"]["load"]["period_err_p99_ms"] == 0.1 and set(out["met"]) == {
        "a", "a_normal", "c"}
    assert main(["bench", "lab", "--seconds", "0.5"]) == 2


def test_bench_fit_times_lrsim_fit_in_fresh_processes():
    """The start-up-included figure of ``lrsim bench fit``: real ``lrsim fit FILE`` processes
    on a run ``lrsim headless --record`` wrote, the warm-up call not counted; the child's
    CPU seconds beside the wall, the load beside both."""
    from app.commands.bench_fit import _startup

    st = _startup("FB", 1, 1)
    assert len(st["walls_s"]) == 1 and st["wall_s"] == st["walls_s"][0]
    # a fit of a 60 s run cannot take less than the interpreter's start-up and the fit's
    # own work; its CPU is the child's (not this process's), within its wall on 2 cores
    assert 0.3 < st["wall_s"] < 120 and 0.3 < st["cpu_s"] <= 2 * st["wall_s"] + 0.1
    assert st["cores"] == os.cpu_count() and st["load_1min"] >= 0
