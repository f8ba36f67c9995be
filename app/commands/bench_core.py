"""``lrsim bench core``: per-tick cost of the loop and of the batch kernel, against the same
60 s FB run simulated with python-control (delays as Pade approximations).

Everything is measured in this one run on this machine; medians of repeats are quoted, since
shared machines are noisy.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

HELP = "per-tick cost of the loop and the batch kernel vs python-control"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg

    p.add_argument("--repeats", type=int, default=15, help="timed repeats per item (15)")
    p.add_argument("--pade", type=int, default=5, help="Pade order of each delay (5)")
    p.add_argument("--no-startup", action="store_true", help="skip the lrsim headless timing")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    add_config_arg(p)


def _median_time(fn, repeats: int) -> tuple[float, object]:
    out = fn()  # warm-up (compilation, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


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


def main(args: argparse.Namespace) -> int:
    import numpy as np

    from app.clock import SimClock
    from app.commands.common import config_from_args, print_json
    from app.loop import run
    from pilot_models.batch import disturbance_terms, simulate_kernel
    from pilot_models.model_pilot import ModelPilot, pack_pilot
    from plant.helicopter import pack_plant
    from plant.task import disturbance, target

    cfg = config_from_args(args, **{"timing.duration_s": 60.0})
    n = cfg.timing.ticks()
    run_s = n * cfg.timing.dt
    r = max(3, args.repeats)
    res: dict[str, float] = {}

    src = ModelPilot(cfg, "FB", remnant=False)
    t_loop, out = _median_time(lambda: run(cfg, SimClock(), src, [], seed=0), r)
    res["loop_ms"] = t_loop * 1e3
    max_loop = out.metrics["max_ey_m"]

    p = pack_plant(cfg)
    q = pack_pilot(cfg, "FB", False)
    w = np.zeros(n)
    d = disturbance_terms(p, n)
    t_warm, frames = _median_time(lambda: simulate_kernel(p, q, w, d, n), r)
    t_cold, _ = _median_time(
        lambda: simulate_kernel(p, q, w, disturbance_terms(p, n, cache=False), n), r
    )
    res["batch_ms"] = t_warm * 1e3
    res["batch_cold_ms"] = t_cold * 1e3
    max_batch = float(np.max(np.abs(frames[cfg.timing.ticks(cfg.timing.measurement_start_s):, 13])))

    import control as ct

    t_grid = np.arange(n) * cfg.timing.dt
    f_t = target(t_grid, cfg)[0]
    f_d = disturbance(t_grid, cfg)
    t_build, sysc = _median_time(lambda: fb_python_control(cfg, args.pade), max(3, r // 3))
    t_ct, resp = _median_time(
        lambda: ct.forced_response(sysc, T=t_grid, U=np.vstack([f_t, f_d])), max(3, r // 3)
    )
    k0 = cfg.timing.ticks(cfg.timing.measurement_start_s)
    max_ct = float(np.max(np.abs(np.ravel(resp.outputs)[k0:])))
    res["python_control_ms"] = t_ct * 1e3
    res["python_control_build_ms"] = t_build * 1e3

    if not args.no_startup:
        cmd = [sys.executable, "-m", "app", "headless", "--json"]
        if args.config:
            cmd += ["--config", args.config]
        subprocess.run(cmd, check=True, capture_output=True)  # warm the numba cache
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            walls.append(time.perf_counter() - t0)
        res["headless_wall_s"] = statistics.median(walls)

    print(f"lrsim bench core: one 60 s FB run ({n} ticks), medians of {r} repeats")
    def row(label: str, ms: float) -> None:
        print(f"  {label:<44} {ms:8.3f} ms {ms * 1e3 / n:7.3f} us/tick "
              f"{run_s * 1e3 / ms:9.0f}x real time")

    row("loop (SimClock, model pilot, score keeper)", res["loop_ms"])
    row("batch kernel, sweep (disturbance cached)", res["batch_ms"])
    row("batch kernel, cold (disturbance computed)", res["batch_cold_ms"])
    print(f"  python-control forced_response (Pade {args.pade}) {res['python_control_ms']:8.2f} ms"
          f"  (+ {res['python_control_build_ms']:.1f} ms to build the {sysc.nstates}-state system)")
    ratio_ct = res["python_control_ms"] / res["batch_ms"]
    ratio_ct_cold = res["python_control_ms"] / res["batch_cold_ms"]
    print(f"  ratios: batch vs python-control {ratio_ct:.0f}x (cold {ratio_ct_cold:.0f}x);"
          f" loop vs python-control "
          f"{res['python_control_ms'] / res['loop_ms']:.1f}x")
    print(f"  max|e_y| window: loop {max_loop:.4f} m, batch {max_batch:.4f} m, python-control "
          f"{max_ct:.4f} m (Pade delays, no stick clamp)")
    if "headless_wall_s" in res:
        print(f"  `lrsim headless` 60 s run, start-up included (cache warm): "
              f"{res['headless_wall_s']:.2f} s wall")
    res.update(
        ratio_batch_vs_python_control=ratio_ct,
        ratio_batch_cold_vs_python_control=ratio_ct_cold,
        loop_us_per_tick=res["loop_ms"] * 1e3 / n,
        batch_us_per_tick=res["batch_ms"] * 1e3 / n,
        max_ey_loop=max_loop,
        max_ey_python_control=max_ct,
    )
    if args.json:
        print_json(res)
    return 0
