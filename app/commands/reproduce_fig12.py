"""``lrsim reproduce fig12``: the roll disturbance f_dphi (Eq. 21, Table 2; the paper's
Fig. 12): its time history over a run, from the plant's own disturbance function
(``plant.task.disturbance``), and its power spectrum over one period (the measurement
window, T_m = 55 s). The paper's text says Fig. 12 also gives the target's spectrum: it is
the third panel. Writes ``fig12.csv`` (t in s, f_d in deg, the CSV layout of
``lrsim export``) and ``fig12.png``.

Spectrum: the DFT of the window's N samples; the one-sided power of bin k is
2 |X_k|^2 / N^2 (|X_0|^2 / N^2 at k = 0), so the bins sum to the window's variance plus its
squared mean, and a sine of amplitude A on harmonic n puts A^2 / 2 into bin n exactly.
"""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "Fig. 12: roll disturbance time history and spectrum (CSV + PNG)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg, add_force_arg

    p.add_argument("--out", required=True, metavar="DIR", help="folder for fig12.csv, .png")
    p.add_argument("--no-plot", action="store_true", help="write the CSV only")
    add_force_arg(p)
    add_config_arg(p)


def line_power(x, dt: float):
    """(omega in rad/s, one-sided power per DFT bin) of samples x (module docstring)."""
    import numpy as np

    n = len(x)
    p = np.abs(np.fft.rfft(x)) ** 2 / (n * n)
    p[1:] *= 2.0
    if n % 2 == 0:
        p[-1] /= 2.0  # the Nyquist bin has no mirror
    return 2.0 * np.pi * np.fft.rfftfreq(n, dt), p


def compute(cfg) -> dict:
    import numpy as np

    from plant.task import disturbance, target

    n = cfg.timing.ticks()
    dt = cfg.timing.dt
    t = np.arange(n) * dt
    f_d = np.degrees(disturbance(t, cfg))
    k0 = int(round(cfg.timing.measurement_start_s * cfg.timing.rate_hz))
    per = int(round(cfg.disturbance.period_s * cfg.timing.rate_hz))
    window = f_d[k0 : k0 + per]
    w, p = line_power(window, dt)
    w_t, p_t = line_power(target(t[k0 : k0 + per], cfg)[0], dt)
    d = cfg.disturbance
    return {
        "t": t, "f_d": f_d, "window": (k0, k0 + len(window)), "omega": w, "power": p,
        "omega_target": w_t, "power_target": p_t,
        "harmonics_rad_s": [2 * np.pi * h / d.period_s for h in d.harmonics],
        "std_window_deg": float(np.std(window)),
        "std_closed_form_deg": d.gain * d.unit_std_deg,
        "max_abs_deg": float(np.max(np.abs(f_d))),
        "whole_period": len(window) == per,
    }


def write_csv(res: dict, path: Path, cfg) -> None:
    from app.config import to_dict
    from sessions.export import csv_json, write_csv_table

    comments = [
        "lrsim reproduce fig12: roll disturbance f_dphi in degrees (SPEC §3, Eq. 21, "
        "plant.task.disturbance)",
        f"ticks: {len(res['t'])}; rate_hz: {cfg.timing.rate_hz:g}; K_dphi: "
        f"{cfg.disturbance.gain:g}; std over one period {res['std_window_deg']:.4f} deg",
        f"config: {csv_json(to_dict(cfg))}",
    ]
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        write_csv_table(fh, ["t", "f_d"], ["s", "deg"], [res["t"], res["f_d"]], comments)


def plot(res: dict, path: Path, cfg) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(3, 1, figsize=(7.0, 7.6), dpi=100,
                           gridspec_kw={"height_ratios": [1.0, 1.1, 0.8]})
    t, f_d = res["t"], res["f_d"]
    k0, k1 = res["window"]
    s = res["std_window_deg"]
    ax[0].plot(t, f_d, color="C0", lw=1.0)
    ax[0].axvspan(t[k0], t[k1 - 1], color="0.92", zorder=0)
    for v in (s, -s):
        ax[0].axhline(v, color="k", ls=":", lw=1.0)
    ax[0].set_xlim(t[0], t[-1])
    ax[0].set_xlabel("t [s]")
    ax[0].set_ylabel("$f_{d\\phi}$ [deg]")
    ax[0].set_title(f"Fig. 12: roll disturbance, $K_{{d\\phi}}$ = {cfg.disturbance.gain:g}: "
                    f"std over one period (grey) {s:.3f} deg (dotted: $\\pm$std)", fontsize=10)
    ax[0].grid(alpha=0.3)
    w, p = res["omega"], res["power"]
    lines = np.flatnonzero(p > 1e-9 * p.max())  # the sines; other bins are rounding noise
    bottom = p[lines].min() / 30.0
    ax[1].vlines(w[lines], bottom, p[lines], color="C3", lw=1.2)
    ax[1].loglog(w[lines], p[lines], "o", color="C3", ms=5,
                 label=f"{len(lines)} lines; Table 2: {len(res['harmonics_rad_s'])} sines")
    ax[1].set_ylim(bottom, p.max() * 5)
    ax[1].set_xlim(0.1, 100)
    ax[1].set_ylabel("power per bin [deg$^2$]")
    ax[1].set_xlabel("$\\omega$ [rad/s]")
    ax[1].set_title("spectrum of $f_{d\\phi}$ over one period (the bins sum to the variance)",
                    fontsize=10)
    ax[1].grid(alpha=0.3, which="both")
    ax[1].legend(fontsize=8, loc="upper right")
    wt, pt = res["omega_target"][1:], res["power_target"][1:]
    ax[2].loglog(wt, np.maximum(pt, 1e-12 * pt.max()), color="C0", lw=1.0)
    ax[2].set_xlim(0.1, 100)
    ax[2].set_ylim(1e-9 * pt.max(), pt.max() * 5)
    ax[2].set_ylabel("power per bin [m$^2$]")
    ax[2].set_xlabel("$\\omega$ [rad/s]")
    ax[2].set_title("spectrum of the target $f_t$ over the same window", fontsize=10)
    ax[2].grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def produce(cfg, out: Path, with_plot: bool = True) -> tuple[dict, list[Path]]:
    res = compute(cfg)
    files = [out / "fig12.csv"]
    write_csv(res, files[0], cfg)
    if with_plot:
        files.append(out / "fig12.png")
        plot(res, files[-1], cfg)
    return res, files


def main(args: argparse.Namespace) -> int:
    from app.commands.common import figure_command

    return figure_command(args, produce, report)


def report(res: dict, files: list[Path], cfg) -> None:
    k0, k1 = res["window"]
    span = "one period" if res["whole_period"] else "less than one period (run too short)"
    print(f"Fig. 12: roll disturbance at K_dphi = {cfg.disturbance.gain:g} deg, "
          f"{len(res['t'])} ticks at {cfg.timing.rate_hz:g} Hz")
    print(f"  std over {span} ({res['t'][k0]:g}-{res['t'][k1 - 1] + cfg.timing.dt:g} s): "
          f"{res['std_window_deg']:.4f} deg (closed form {res['std_closed_form_deg']:.4f})")
    print(f"  max |f_d| {res['max_abs_deg']:.3f} deg")
    print("wrote " + ", ".join(str(f) for f in files))
