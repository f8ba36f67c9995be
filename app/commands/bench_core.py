"""``lrsim bench core``: per-tick cost of the loop and of the batch kernel, against the same
60 s FB run simulated with python-control (delays as Pade approximations).

Everything is measured in this one run on this machine; medians of repeats are quoted, since
shared machines are noisy. python-control is the ``bench`` extra (``pip install
'lrsim[bench]'``); without it the comparison is skipped, saying so in one line.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

from app.commands.bench_harness import Bench, Case, Column, Ratio, Report, Table, measure

#: The highest Pade order offered: python-control's coefficients divide by zero at 1000, and
#: the default 5 already follows each delay well past the loop's crossover.
MAX_PADE = 12


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg

    p.add_argument("--pade", type=int, default=5,
                   help=f"Pade order of each delay, 1..{MAX_PADE} (5)")
    p.add_argument("--no-startup", action="store_true", help="skip the lrsim headless timing")
    add_config_arg(p)


def fb_python_control(cfg, pade_order: int):
    """The FB closed loop of Fig. 3 as a python-control interconnection, delays as Pade
    approximants; returns the system with inputs (f_t, f_dphi) and output e_y."""
    import control as ct

    pc = cfg.pilot
    s = ct.tf("s")
    p_phi = ct.tf(*ct.pade(pc.tau_e_phi_s, pade_order))
    p_y = ct.tf(*ct.pade(pc.tau_e_y_s, pade_order))
    w, z = pc.omega_nms, pc.zeta_nms
    h_nms = ct.tf([w * w], [1.0, 2.0 * z * w, w * w])
    g_e = h_nms * pc.K_e_phi * p_phi * pc.K_e_y * (pc.T_e_y_s * s + 1.0) * p_y
    g_phi = h_nms * pc.K_e_phi * p_phi
    blocks = [
        ct.tf2ss(g_e, inputs="e_y", outputs="u1"),
        ct.tf2ss(g_phi, inputs="phi", outputs="u2"),
        ct.tf2ss(ct.tf([cfg.helicopter.K_c_phi], [1.0, 0.0]), inputs="u", outputs="phi_u"),
        ct.tf2ss(ct.tf([cfg.helicopter.K_c_y], [1.0, 0.0, 0.0]), inputs="phi", outputs="y"),
        ct.summing_junction(["u1", "-u2"], "u"),
        ct.summing_junction(["phi_u", "f_d"], "phi"),
        ct.summing_junction(["f_t", "-y"], "e_y"),
    ]
    return ct.interconnect(blocks, inputs=["f_t", "f_d"], outputs=["e_y"])


def python_control_cases(cfg, pade_order: int) -> list[Case]:
    """The named alternative: the same run as a python-control ``forced_response``, and the
    time to build its system."""
    import control as ct
    import numpy as np

    from plant.task import disturbance, target

    t_grid = np.arange(cfg.timing.ticks()) * cfg.timing.dt
    u = np.vstack([target(t_grid, cfg)[0], disturbance(t_grid, cfg)])
    sysc = fb_python_control(cfg, pade_order)
    return [
        Case("python_control", f"python-control forced_response (Pade {pade_order})",
             lambda _: ct.forced_response(sysc, T=t_grid, U=u), warmup=True),
        Case("python_control_build", "python-control, building the system",
             lambda _: fb_python_control(cfg, pade_order), warmup=True),
    ]


def one_blas_thread():
    """``(context, what)``: BLAS held to one thread while the cases are measured, unless the
    user set OPENBLAS_NUM_THREADS. Only python-control uses BLAS here, and its forced_response
    leaves OpenBLAS threads spinning: on a busy 2-core machine that doubled its own time and,
    interleaved, that of every case after it (on a quiet one it is as fast on one thread).
    Needs threadpoolctl (the ``bench`` extra, with python-control); enter it once
    python-control, hence scipy, is loaded."""
    import contextlib

    user = os.environ.get("OPENBLAS_NUM_THREADS")
    if user is not None:
        return contextlib.nullcontext(), user
    try:
        from threadpoolctl import threadpool_limits
    except ModuleNotFoundError:
        return contextlib.nullcontext(), "unset"
    return threadpool_limits(limits=1, user_api="blas"), "1"


def measure_core(args: argparse.Namespace) -> Report:
    import numpy as np

    from app.commands.bench_harness import missing
    from app.commands.common import config_from_args
    from app.errors import UsageError
    from app.runs import RunSpec, fly
    from pilot_models.batch import disturbance_terms, simulate_kernel
    from pilot_models.model_pilot import ModelPilot, pack_pilot
    from plant.helicopter import pack_plant

    if not 1 <= args.pade <= MAX_PADE:
        raise UsageError(f"--pade {args.pade}: must be within 1..{MAX_PADE}")
    cfg = config_from_args(args, **{"timing.duration_s": 60.0})
    n = cfg.timing.ticks()
    run_s = n * cfg.timing.dt
    k0 = cfg.timing.ticks(cfg.timing.measurement_start_s)
    src = ModelPilot(cfg, "FB", remnant=False)
    spec = RunSpec(cfg, input="model", pilot="FB", remnant=False)
    p = pack_plant(cfg)
    q = pack_pilot(cfg, "FB", False)
    w = np.zeros(n)
    d = disturbance_terms(p, n)
    cases = [
        Case("loop", "loop (run builder: SimClock, model pilot, score keeper)",
             lambda _: fly(spec, source=src), warmup=True),
        Case("batch", "batch kernel, sweep (disturbance cached)",
             lambda _: simulate_kernel(p, q, w, d, n), warmup=True, inner=10),
        Case("batch_cold", "batch kernel, cold (disturbance computed)",
             lambda _: simulate_kernel(p, q, w, disturbance_terms(p, n, cache=False), n),
             warmup=True, inner=10),
    ]
    has_ct = not missing("control", "python-control", "the comparison with it")
    if has_ct:
        cases += python_control_cases(cfg, args.pade)
    limit, blas = one_blas_thread()
    with limit:
        res = measure(cases, args.repeats)

    max_loop = res.last["loop"].metrics["max_ey_m"]
    max_batch = float(np.max(np.abs(res.last["batch"][k0:, 13])))
    out = {"loop_ms": res.median("loop") * 1e3, "batch_ms": res.median("batch") * 1e3,
           "batch_cold_ms": res.median("batch_cold") * 1e3}
    notes = [f"  max|e_y| window: loop {max_loop:.4f} m, batch {max_batch:.4f} m"]
    ratios = []
    if has_ct:
        max_ct = float(np.max(np.abs(np.ravel(res.last["python_control"].outputs)[k0:])))
        out.update(python_control_ms=res.median("python_control") * 1e3,
                   python_control_build_ms=res.median("python_control_build") * 1e3,
                   max_ey_python_control=max_ct)
        notes = [f"  python-control: + {out['python_control_build_ms']:.1f} ms to build the "
                 f"{res.last['python_control_build'].nstates}-state system",
                 f"{notes[0]}, python-control {max_ct:.4f} m (Pade delays, no stick clamp)"]
        vs = "python_control"
        ratios = [
            Ratio(vs, "batch", "batch vs python-control", "ratio_batch_vs_python_control"),
            Ratio(vs, "batch_cold", "batch cold vs python-control",
                  "ratio_batch_cold_vs_python_control"),
            Ratio(vs, "loop", "loop vs python-control", fmt=".1f"),
        ]
    tables = [Table(
        f"lrsim bench core: one 60 s FB run ({n} ticks), medians of {args.repeats} repeats "
        f"(BLAS threads: {blas})",
        res,
        [Column("ms", f=lambda s: s * 1e3),
         Column("us/tick", f=lambda s: s * 1e6 / n),
         Column("x real time", fmt=".0f", f=lambda s: run_s / s)],
        rows=[k for k in res.cases if k != "python_control_build"],
        ratios=ratios,
        notes=notes,
    )]
    if not args.no_startup:
        cmd = [sys.executable, "-m", "app", "headless", "--json"]
        if args.config:
            cmd += ["--config", args.config]
        wall = measure([Case("headless", "`lrsim headless` 60 s run, start-up included",
                             lambda _: subprocess.run(cmd, check=True, capture_output=True),
                             warmup=True)], 3)  # the warm-up warms the numba cache
        tables.append(Table("start-up (cache warm):", wall, [Column("s wall", fmt=".2f")]))
        out["headless_wall_s"] = wall.median("headless")
    out.update(
        loop_us_per_tick=out["loop_ms"] * 1e3 / n,
        batch_us_per_tick=out["batch_ms"] * 1e3 / n,
        max_ey_loop=max_loop,
        blas_threads=blas,
    )
    return Report(tables, json=out)


BENCH = Bench("per-tick cost of the loop and the batch kernel vs python-control", measure_core,
              add_arguments, repeats=15, repeats_help="timed repeats of every item, interleaved")
