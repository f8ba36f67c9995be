"""``lrsim reproduce fig1``: the lateral target f_t and its time derivatives (the paper's
Fig. 1, SPEC §2), sampled at the run's ticks from the plant's own target function
(``plant.task.target``). Writes ``fig1.csv`` (t, f_t, f_t_dot, f_t_ddot in SI units, the
CSV layout of ``lrsim export``) and ``fig1.png``."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "Fig. 1: target position, velocity and acceleration over a run (CSV + PNG)"
#: One knot in m/s (1852 m per hour).
KNOT = 1852.0 / 3600.0
COLUMNS = ("t", "f_t", "f_t_dot", "f_t_ddot")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg, add_force_arg

    p.add_argument("--out", required=True, metavar="DIR", help="folder for fig1.csv, fig1.png")
    p.add_argument("--no-plot", action="store_true", help="write the CSV only")
    add_force_arg(p)
    add_config_arg(p)


def compute(cfg) -> dict:
    """f_t and its first two derivatives at t_k = k dt over the configured run, and the
    figure's numbers (peaks, the reposition start and end times)."""
    import numpy as np

    from plant.task import target

    n = cfg.timing.ticks()
    t = np.arange(n) * cfg.timing.dt
    f, fd, fdd, _ = target(t, cfg)
    tg = cfg.target
    marks = sorted({o for o in tg.onsets_s} | {o + tg.reposition_s for o in tg.onsets_s})
    k = int(np.argmax(np.abs(fd)))
    return {
        "t": t, "f_t": f, "f_t_dot": fd, "f_t_ddot": fdd, "marks_s": marks,
        "peak_position_m": float(np.max(np.abs(f))),
        "peak_velocity_m_s": float(abs(fd[k])), "peak_velocity_kt": float(abs(fd[k]) / KNOT),
        "peak_velocity_t_s": float(t[k]),
        "peak_acceleration_m_s2": float(np.max(np.abs(fdd))),
    }


def write_csv(res: dict, path: Path, cfg) -> None:
    from app.config import to_dict
    from plant.channels import UNITS
    from sessions.export import csv_json, write_csv_table

    comments = [
        "lrsim reproduce fig1: target f_t and its derivatives (SPEC §2, plant.task.target)",
        f"ticks: {len(res['t'])}; rate_hz: {cfg.timing.rate_hz:g}",
        f"config: {csv_json(to_dict(cfg))}",
    ]
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        write_csv_table(fh, list(COLUMNS), [UNITS[c] for c in COLUMNS],
                        [res[c] for c in COLUMNS], comments)


def plot(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = res["t"]
    fig, ax = plt.subplots(3, 1, figsize=(7.0, 6.4), dpi=100, sharex=True)
    rows = [
        ("f_t", "$f_t$ [m]", f"peak {res['peak_position_m']:.2f} m"),
        ("f_t_dot", "$\\dot f_t$ [m/s]", f"peak {res['peak_velocity_m_s']:.2f} m/s = "
                                          f"{res['peak_velocity_kt']:.1f} kt"),
        ("f_t_ddot", "$\\ddot f_t$ [m/s$^2$]", f"peak {res['peak_acceleration_m_s2']:.3f} m/s$^2$"),
    ]
    for a, (key, label, note) in zip(ax, rows):
        a.plot(t, res[key], color="C0", lw=1.6)
        for m in res["marks_s"]:
            a.axvline(m, color="C2", lw=1.0)
        a.set_ylabel(label)
        a.grid(alpha=0.3)
        a.text(0.99, 0.95, note, transform=a.transAxes, ha="right", va="top", fontsize=9)
    ax[-1].set_xlabel("t [s]")
    ax[-1].set_xlim(t[0], t[-1])
    ax[0].set_title("Fig. 1: lateral target $f_t$ and its derivatives "
                    "(green: start and end of each reposition)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def produce(cfg, out: Path, with_plot: bool = True) -> tuple[dict, list[Path]]:
    res = compute(cfg)
    files = [out / "fig1.csv"]
    write_csv(res, files[0], cfg)
    if with_plot:
        files.append(out / "fig1.png")
        plot(res, files[-1])
    return res, files


def main(args: argparse.Namespace) -> int:
    from app.commands.common import figure_command

    return figure_command(args, produce, report)


def report(res: dict, files: list[Path], cfg) -> None:
    print(f"Fig. 1: target over {res['t'][-1] + cfg.timing.dt:g} s at {cfg.timing.rate_hz:g} Hz")
    print(f"  peak position     {res['peak_position_m']:.2f} m")
    print(f"  peak velocity     {res['peak_velocity_m_s']:.4f} m/s = "
          f"{res['peak_velocity_kt']:.2f} kt (t = {res['peak_velocity_t_s']:g} s; "
          "the paper: approximately 35 knots)")
    print(f"  peak acceleration {res['peak_acceleration_m_s2']:.4f} m/s^2")
    print("wrote " + ", ".join(str(f) for f in files))
