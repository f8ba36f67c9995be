"""``lrsim bench render``: the time to draw one frame of a scene into the lab's window (draw
and flip), over the frames of a model pilot's run, with the canvas the lab uses (compiled
strip and line fills) and with the same canvas drawing through ``pygame.draw`` alone,
interleaved. The figure that counts for a subject is the one ``lrsim run --json`` reports
from inside the loop (``timing.render_p99_ms``); this isolates the drawing."""

from __future__ import annotations

import argparse

HELP = "frame render time: the lab's canvas vs pygame.draw alone"

VARIANTS = {"compiled": "lrsim canvas (compiled fills)", "pygame": "pygame.draw only"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg

    p.add_argument("--scene", choices=("outside", "schematic"), default="outside")
    p.add_argument(
        "--seconds", type=float, default=20.0, help="run whose frames are drawn (default 20)"
    )
    p.add_argument("--repeats", type=int, default=3, help="passes per canvas (default 3)")
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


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


def main(args: argparse.Namespace) -> int:
    import numpy as np

    from app.commands.common import config_from_args, print_json
    from app.display import Window
    from app.errors import UsageError
    from scenes import make_scene

    if not (0.5 <= args.seconds <= 600):
        raise UsageError(f"--seconds {args.seconds}: must be within 0.5..600")
    if not (1 <= args.repeats <= 20):
        raise UsageError(f"--repeats {args.repeats}: must be within 1..20")
    cfg = config_from_args(args)
    states = frame_states(cfg, args.seconds)
    window = Window(cfg, title="lrsim bench render")
    try:
        scene = make_scene(args.scene, cfg, window.width, window.height)
        runs: dict[str, list] = {k: [] for k in VARIANTS}
        for _ in range(args.repeats):
            for kind in VARIANTS:
                runs[kind].append(draw_times(window, scene, states, kind == "compiled") * 1e3)
        bits = window.surface.get_bitsize()
    finally:
        window.close()
    med = {
        kind: {
            "p50_ms": float(np.median([np.percentile(r, 50) for r in rs])),
            "p99_ms": float(np.median([np.percentile(r, 99) for r in rs])),
            "max_ms": float(np.median([r.max() for r in rs])),
        }
        for kind, rs in runs.items()
    }
    ratio = {
        q: med["pygame"][q] / max(med["compiled"][q], 1e-12) for q in ("p50_ms", "p99_ms")
    }
    result = {
        "scene": args.scene,
        "window": [window.width, window.height],
        "bits_per_pixel": bits,
        "frames": len(states),
        "repeats": args.repeats,
        "median": med,
        "pygame_over_compiled": ratio,
    }
    if args.json:
        print_json(result)
        return 0
    print(
        f"{args.scene} scene at {window.width}x{window.height} ({bits}-bit), {len(states)} "
        f"frames of a model run x {args.repeats}, draw + flip, medians:"
    )
    print(f"  {'canvas':32s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}")
    for kind, label in VARIANTS.items():
        m = med[kind]
        print(f"  {label:32s} {m['p50_ms']:8.3f} {m['p99_ms']:8.3f} {m['max_ms']:8.3f}")
    print(
        f"  pygame.draw alone is {ratio['p50_ms']:.2f}x slower at p50, "
        f"{ratio['p99_ms']:.2f}x at p99 (inside the loop: lrsim run --json, timing.render_*)"
    )
    return 0
