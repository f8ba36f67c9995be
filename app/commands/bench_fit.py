"""``lrsim bench fit``: fitting the paper's pilot model to one 60 s run (``lrsim fit``) with
the compiled kernels, against the named alternative in the same run: scipy
``least_squares`` with its own forward differences over a pure-Python simulation of the same
model, from the same start, on the same data (``pilot_models.fit.bench_fit``). Target: one
run in <= 2 s wall, start-up included: ``lrsim fit FILE`` in a fresh process on a recorded
run file is timed too (wall and CPU; the compile cache warmed by a first call), with the
machine's load beside it (the target is about a quiet machine; a shared one is not)."""

from __future__ import annotations

import argparse

from app.commands import bench_harness as h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="RLFF", help="the model pilot that flies the run (RLFF)")
    p.add_argument("--seed", type=int, default=0, help="its remnant seed (0)")
    p.add_argument("--startup-models", default="FB,RFF,LFF,RLFF", metavar="LIST",
                   help="the models whose runs `lrsim fit FILE` is timed on in fresh "
                   "processes (all four: their fits differ in work, FB's most)")
    p.add_argument("--no-startup", action="store_true",
                   help="skip timing `lrsim fit FILE` in a fresh process")


#: What a fresh ``lrsim fit`` is timed with: the default (two cores: the fit's twin) and
#: the named alternative, one core.
STARTUP_VARIANTS = {"default": [], "one core": ["--workers", "1"]}


def _startup(model: str, seed: int, repeats: int,
             variants: dict[str, list[str]] | None = None) -> dict:
    """``lrsim fit FILE`` in fresh processes on a run recorded by ``lrsim headless``: the
    wall and CPU seconds (user + system of the child) of each, after a warm-up call, per
    variant (extra arguments; the variants alternate, so that the machine's drift falls on
    both). Python's bytecode cache is on in the children, as on a user's machine ("compile
    caches warm"), whatever PYTHONDONTWRITEBYTECODE says here: without it every module of
    lrsim is compiled from source at each start (~0.15 s)."""
    import os
    import statistics
    import subprocess
    import sys
    import tempfile
    import time

    variants = variants or {"default": []}
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    out: dict = {"model": model, "variants": {}}
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, f"{model}-{seed}.lrrun")
        subprocess.run([sys.executable, "-m", "app", "headless", "--pilot", model, "--seed",
                        str(seed), "--record", path], check=True, capture_output=True, env=env)
        walls: dict[str, list[float]] = {v: [] for v in variants}
        cpus: dict[str, list[float]] = {v: [] for v in variants}
        for i in range(repeats + 1):
            for name, extra in variants.items():
                before = os.times()
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "app", "fit", *extra, path], check=True,
                               capture_output=True, env=env)
                wall = time.perf_counter() - t0
                after = os.times()
                if i:  # the first round warms the compile caches
                    walls[name].append(wall)
                    cpus[name].append(after.children_user - before.children_user
                                      + after.children_system - before.children_system)
    for name in variants:
        out["variants"][name] = {"wall_s": statistics.median(walls[name]),
                                 "cpu_s": statistics.median(cpus[name]),
                                 "walls_s": walls[name]}
    first = out["variants"][next(iter(variants))]
    out.update(wall_s=first["wall_s"], cpu_s=first["cpu_s"], walls_s=first["walls_s"],
               load_1min=os.getloadavg()[0], cores=os.cpu_count(),
               bytecode_cache=True)
    return out


def measure_fit(args: argparse.Namespace) -> h.Report:
    from app.commands.common import check_seed
    from app.config import load_config
    from app.errors import UsageError
    from pilot_models.config import DEFAULT_SETS as PILOTS
    from pilot_models.fit import bench_fit

    check_seed(args.seed)
    models = [m.strip() for m in args.startup_models.split(",") if m.strip()]
    for m in models:
        if m not in PILOTS:
            raise UsageError(f"--startup-models: {m!r} is not one of {', '.join(PILOTS)}")
    res = bench_fit(load_config(), args.model, args.seed, repeats=args.repeats,
                    alt_repeats=1)
    lines = [
        f"  one {res['samples']}-sample run of {res['model']} (seed {res['seed']}), "
        f"method {res['method']}, delays {res['delays_ticks']} ticks:",
        f"    the whole fit (scan, starts, delays, standard errors), in-process: "
        f"{res['fit_s']:.2f} s on one core, {res['fit_two_cores_s']:.2f} s on two "
        f"({res['two_cores_ratio']:.2f}x; "
        + ("the same result" if res["two_cores_same_result"] else "A DIFFERENT RESULT")
        + ")",
        f"    one least-squares solve, compiled kernels: {res['solve_s'] * 1e3:.0f} ms; "
        f"plain scipy over a Python simulation: {res['plain_scipy_python_s']:.2f} s "
        f"({res['ratio']:.0f}x)",
        f"    the whole fit done plainly: {res['whole_fit_plain_s']:.1f} s "
        f"({res['whole_ratio']:.0f}x); largest parameter difference "
        f"{res['whole_max_param_difference']:.2g}",
    ]
    if not args.no_startup:
        res["startup"] = []
        lines.append(f"  `lrsim fit FILE` in fresh processes, start-up included (caches "
                     f"warm), median of {args.repeats} (target 2 s):")
        for m in models:
            st = _startup(m, args.seed, args.repeats, STARTUP_VARIANTS)
            res["startup"].append(st)
            v = st["variants"]
            d, one = v["default"], v["one core"]
            verdict = "meets" if d["wall_s"] <= 2.0 else "MISSES"
            lines.append(
                f"    {m:<5} {d['wall_s']:.2f} s wall, {d['cpu_s']:.2f} s CPU ({verdict}); "
                f"one core (--workers 1): {one['wall_s']:.2f} s wall, {one['cpu_s']:.2f} s "
                f"CPU (load {st['load_1min']:.1f} on {st['cores']} cores)")
    return h.Report([], lines, res)


BENCH = h.Bench("the pilot-model fit of one run vs plain scipy over a Python simulation",
                measure_fit, add_arguments, repeats=3)
