"""``lrsim bench render``: the time to draw one frame of a scene into the lab's window (draw
and flip), over the frames of a model pilot's run, with the canvas the lab uses (compiled
strip and line fills) and with the same canvas drawing through ``pygame.draw`` alone,
interleaved. The figure that counts for a subject is the one ``lrsim run --json`` reports
from inside the loop (``timing.render_p99_ms``); this isolates the drawing."""

from __future__ import annotations

import argparse

from app.commands.bench_harness import Bench, Case, Column, Ratio, Report, Table, measure

VARIANTS = {"compiled": "lrsim canvas (compiled fills)", "pygame": "pygame.draw only"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg

    p.add_argument("--scene", choices=("outside", "schematic"), default="outside")
    p.add_argument(
        "--seconds", type=float, default=20.0, help="run whose frames are drawn (default 20)"
    )
    add_config_arg(p)


def frame_states(cfg, seconds: float) -> list:
    """The scene states of a model pilot's run (remnant on), countdown included."""
    from pilot_models.batch import simulate
    from plant.timeline import Timeline
    from scenes.state import SceneState

    frames = simulate(cfg, duration_s=seconds)
    tl = Timeline.from_config(cfg, seconds)
    return [SceneState.from_frame(f, tl.countdown(float(f[0]))) for f in frames]


def draw_times(window, scene, states, compiled: bool):
    """Seconds per frame (draw + flip) of every state, on a fresh canvas of the window."""
    import time

    import numpy as np

    from io_devices.sdl import PUMP
    from scenes.canvas import SurfaceCanvas

    canvas = SurfaceCanvas(window.surface, compiled=compiled)
    scene.draw(canvas, states[0])  # fonts, caches and compiled code loaded first
    out = np.empty(len(states))
    clock = time.perf_counter
    for i, st in enumerate(states):
        t0 = clock()
        scene.draw(canvas, st)
        window.flip()
        out[i] = clock() - t0
    PUMP.pump()  # keep the window responsive between passes
    return out


def measure_render(args: argparse.Namespace) -> Report:
    import numpy as np

    from app.commands.common import config_from_args
    from app.display import Window
    from app.errors import UsageError
    from scenes import make_scene

    if not (0.5 <= args.seconds <= 600):
        raise UsageError(f"--seconds {args.seconds}: must be within 0.5..600")
    cfg = config_from_args(args)
    states = frame_states(cfg, args.seconds)
    window = Window(cfg, title="lrsim bench render")

    def frame_ms(compiled: bool):
        def fn(_: int) -> dict:
            ms = draw_times(window, scene, states, compiled) * 1e3
            return {"p50_ms": float(np.percentile(ms, 50)),
                    "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max())}
        return fn

    try:
        scene = make_scene(args.scene, cfg, window.width, window.height)
        res = measure([Case(kind, label, frame_ms(kind == "compiled"), timed=False)
                       for kind, label in VARIANTS.items()], args.repeats)
        bits = window.surface.get_bitsize()
    finally:
        window.close()
    table = Table(
        f"{args.scene} scene at {window.width}x{window.height} ({bits}-bit), {len(states)} "
        f"frames of a model run x {args.repeats}, draw + flip, medians:",
        res,
        [Column("p50 ms", "p50_ms"), Column("p99 ms", "p99_ms"), Column("max ms", "max_ms")],
        first="canvas",
        ratios=[Ratio("pygame", "compiled", q[:3], ("pygame_over_compiled", q), q, fmt=".2f")
                for q in ("p50_ms", "p99_ms")],
        ratios_title="pygame.draw alone vs the canvas, same run",
        spread="p99_ms",
    )
    out = {
        "scene": args.scene,
        "window": [window.width, window.height],
        "bits_per_pixel": bits,
        "frames": len(states),
        "median": {kind: res.medians(kind) for kind in VARIANTS},
    }
    note = "  inside the loop: lrsim run --json, timing.render_*"
    return Report([table], [note], out)


BENCH = Bench("frame render time: the lab's canvas vs pygame.draw alone", measure_render,
              add_arguments, repeats=3, max_repeats=20,
              repeats_help="passes per canvas, interleaved")
