"""Pieces shared by the subcommands: the config option, overrides, JSON output."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from app.config import Config, load_config
from sessions.files import json_safe  # noqa: F401 - re-exported for the commands


def add_config_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config", metavar="FILE", help="YAML file overriding any part of the defaults"
    )


def config_from_args(args: argparse.Namespace, **overrides: Any) -> Config:
    """The packaged defaults, the user's --config file, then command-line overrides
    (dotted keys; None values are skipped)."""
    cfg = load_config(getattr(args, "config", None))
    changes = {k: v for k, v in overrides.items() if v is not None}
    return cfg.replace(**changes) if changes else cfg


def check_seed(seed: Any, what: str = "--seed") -> int:
    """A run's seed: a whole number numpy's generators take and a run file stores as an
    integer (0..2**64 - 1); anything else is a UsageError naming ``what``."""
    from app.errors import UsageError
    from sessions.runfile import SEED_MAX

    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
        raise UsageError(f"{what} {seed!r}: a seed is a whole number within 0..{SEED_MAX} "
                         "(2**64 - 1)")
    return seed


def print_json(obj: Any) -> None:
    """One JSON object on one line (the last line of stdout, for scripts)."""
    print(json.dumps(json_safe(obj), separators=(",", ":")))


def output_dir(path: str) -> Path:
    """The output folder of a command, created if needed (a clear error if it cannot be)."""
    from sessions.outputs import check_folder

    return check_folder(path)


def add_motion_arg(p: argparse.ArgumentParser, what: str = "stream motion cues") -> None:
    """``--motion [ENDPOINT]``: the same option on headless, run and replay."""
    p.add_argument(
        "--motion",
        nargs="?",
        const="",
        default=None,
        metavar="ENDPOINT",
        help=f"{what} to a bridge (default endpoint: motion.endpoint of the config, "
        "tcp://127.0.0.1:5556); see docs/MOTION.md",
    )


def add_pilot_arg(p: argparse.ArgumentParser, what: str = "pilot parameter set") -> None:
    """``--pilot NAME``: a set of the config's ``pilot.sets`` (Table 1's FB, RFF, LFF, RLFF
    and any a ``--config`` file adds), checked once the config is read (``check_pilot``)."""
    p.add_argument(
        "--pilot", default=None, metavar="SET",
        help=f"{what}: FB, RFF, LFF, RLFF or a set of the config's pilot.sets "
        "(default pilot.model, RLFF)",
    )


def check_pilot(cfg: Config, pilot: str | None) -> None:
    """A ``--pilot`` that the config has no set for: one line, exit 2."""
    from app.errors import UsageError
    from pilot_models.config import pilot_sets

    if pilot is not None and pilot not in pilot_sets(cfg):
        raise UsageError(f"--pilot {pilot}: not one of {', '.join(pilot_sets(cfg))} "
                         "(pilot.sets of the config)")


def add_rt_priority_arg(p: argparse.ArgumentParser, when: str = "") -> None:
    p.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="N",
        help=f"{when}run the tick loop under SCHED_FIFO priority N (1-99; Linux, needs "
        "CAP_SYS_NICE or an rtprio limit) with its memory locked: ticks stay on time on a busy "
        "machine (where refused: one warning, and the run's timing says so). Default "
        "timing.rt_priority (10); 0: normal priority",
    )


def check_rt_priority(priority: int | None) -> None:
    from app.errors import UsageError

    if priority is not None and not (0 <= priority <= 99):
        raise UsageError(f"--rt-priority {priority}: must be within 0..99")


def add_scene_arg(p: argparse.ArgumentParser) -> None:
    from scenes import SCENES

    p.add_argument("--scene", choices=SCENES.names(), default=None,
                   help="the scene (display.scene; default outside, the out-of-the-window view)")


def screenshot_times(text: str) -> tuple[float, ...]:
    """``--screenshot-at S[,S...]``: run times in seconds."""
    from app.errors import UsageError
    from plant.config import MAX_DURATION_S

    try:
        times = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise UsageError(f"--screenshot-at {text!r}: give run times in s, e.g. 12,17.5") from None
    for t in times:
        if not 0.0 <= t <= MAX_DURATION_S:  # NaN fails this too
            raise UsageError(
                f"--screenshot-at {t:g}: a run time must be within 0..{MAX_DURATION_S:g} s")
    if len(times) > 1000:
        raise UsageError(f"--screenshot-at: {len(times)} times is too many (at most 1000)")
    return times


def add_lsl_args(p: argparse.ArgumentParser, what: str = "stream") -> None:
    """``--lsl`` and ``--lsl-wait S`` (Lab Streaming Layer, README)."""
    p.add_argument("--lsl", action="store_true",
                   help=f"{what} every tick's frame and the run's markers to Lab Streaming Layer "
                   "(streams 'lrsim' and 'lrsim-markers'; needs lrsim[lsl])")
    p.add_argument("--lsl-wait", type=float, default=None, metavar="S",
                   help="with --lsl: start only once both streams have a consumer "
                   "(LabRecorder), or after S seconds")


def check_lsl_args(args: argparse.Namespace) -> float | None:
    from app.errors import UsageError

    wait = getattr(args, "lsl_wait", None)
    if wait is None:
        return None
    if not args.lsl:
        raise UsageError("--lsl-wait: only with --lsl")
    if not (0.0 <= wait <= 3600.0):
        raise UsageError(f"--lsl-wait {wait}: must be within 0..3600 s")
    return wait


def add_force_arg(p: argparse.ArgumentParser) -> None:
    """``--force`` of the commands that write into a folder (``sessions.outputs``)."""
    p.add_argument("--force", action="store_true",
                   help="replace files in the output folder that lrsim did not write (never a "
                   "run file)")


def staged(args: argparse.Namespace, out: Path, produce, *a):
    """``produce(staging_dir, *a) -> (result, files)`` under the output rule of a reproduced
    figure (``sessions.outputs``): an earlier figure is replaced, a foreign file only with
    --force; the files are returned where they end up in ``out``."""
    from sessions.outputs import Outputs

    with Outputs("reproduced figure", force=getattr(args, "force", False)).folder(out) as st:
        res, files = produce(st.dir, *a)
    return res, [st.final(f) for f in files]


def figure_command(args: argparse.Namespace, produce, report) -> int:
    """The body of a ``lrsim reproduce figN`` command: the output folder, the config, the
    figure's ``produce(cfg, out, with_plot) -> (result, files)`` and ``report``."""
    out = output_dir(args.out)
    cfg = config_from_args(args)
    res, files = staged(args, out, lambda d: produce(cfg, d, not args.no_plot))
    report(res, files, cfg)
    return 0
