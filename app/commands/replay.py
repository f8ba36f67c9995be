"""``lrsim replay FILE``: fly a recorded run again (the same loop, a replay source).

Watching: the scene in the lab's window with a time bar (elapsed / total, onsets, e_y), on
the wall clock at real time or ``--speed X``; ``--motion`` also re-streams the motion cues
to a bridge from the same loop. Esc or closing the window stops it (exit 0).
``--verify`` re-simulates it headless and checks the physics bit for bit (exit 1 with the
first differing tick otherwise).

The physics (plant, task, disturbance, timeline) is always the recorded configuration; the
``display`` and ``motion`` sections are this lab's (defaults + ``--config``): the window,
the scene and the bridge to stream to belong to where the replay is watched.
"""

from __future__ import annotations

import argparse
import math

from app.commands.common import add_config_arg, add_motion_arg, motion_counts, print_json

#: Endings of a watched replay that are not failures.
CLEAN_ENDINGS = ("completed", "stopped by operator", "end of recording")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="replay a recorded run in the scene; --verify re-simulates")
    p.add_argument("file", metavar="FILE", help="a .lrrun file")
    p.add_argument(
        "--verify", action="store_true",
        help="re-simulate from the recorded stick (and the model pilot's seed) and check "
        "phi, y, e_y, f_t, f_d bit for bit; exit 1 with the first differing tick",
    )
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="playback speed, times real time (0.01..100, default 1)")
    p.add_argument(
        "--scene", choices=("outside", "schematic"), default=None,
        help="out-of-the-window view (default) or the schematic of Fig. 2",
    )
    p.add_argument(
        "--screenshots", metavar="DIR", default=None, help="save PNG frames of the scene into DIR"
    )
    p.add_argument(
        "--screenshot-at", metavar="S[,S...]", default="17",
        help="run times of the screenshots (default 17)",
    )
    add_motion_arg(p, "re-stream the motion cues")
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


class EveryNth:
    """Passes every ``n``-th frame to a per-tick sink (the display), plus the screenshot
    ticks and the last tick; all else goes through. At ``--speed X`` the loop runs X times
    100 ticks a second: drawing each would cap the replay at the render rate, so the window
    is drawn at about 100 frames a second instead, whatever the speed."""

    def __init__(self, sink, n: int, keep_times: tuple[float, ...] = ()) -> None:
        self.sink = sink
        self.n = max(1, int(n))
        self.keep_times = tuple(keep_times)
        self._keep: set[int] = set()
        self._last = -1

    def start(self, run) -> None:
        self._keep = {run.timeline.tick_of(t) for t in self.keep_times}
        self._last = run.timeline.n_ticks - 1
        self.sink.start(run)

    def on_event(self, k: int, name: str, data: dict) -> None:
        self.sink.on_event(k, name, data)

    def on_frame(self, k: int, frame) -> None:
        if k % self.n == 0 or k in self._keep or k == self._last:
            self.sink.on_frame(k, frame)

    def on_block(self, k0: int, rows) -> None:  # never called: the loop skips unused hooks
        pass

    def stats(self) -> dict:
        return {**self.sink.stats(), "replay_draw_every_tick": self.n}

    def close(self, outcome) -> None:
        self.sink.close(outcome)


def watch_config(data, local):
    """The recorded configuration with this lab's ``display`` and ``motion`` sections."""
    import dataclasses

    return dataclasses.replace(data.config, display=local.display, motion=local.motion)


def time_bar(data, cfg, speed: float = 1.0):
    """The time bar of this recording: the planned length, the onsets and the measurement
    start of its timeline, and where the file ends if it is torn."""
    from app.timeline import Timeline
    from scenes.timebar import TimeBar
    from sessions.replay import replay_duration_s

    tl = Timeline.from_config(cfg, replay_duration_s(data))
    return TimeBar(
        tl.duration_s, tl.onsets_s, tl.measurement_start_s,
        recorded_s=data.n_ticks / data.rate_hz, speed=speed,
    )


def display_sinks(cfg, data, window, *, speed: float = 1.0, screenshots: str | None = None,
                  screenshot_times: tuple[float, ...] = (), show_score: bool = True) -> list:
    """The sinks that show a replay: the lab's display sink drawing the scene with the time
    bar over it."""
    from app.display import DisplaySink
    from scenes import make_scene
    from scenes.timebar import Overlaid

    scene = make_scene(cfg.display.scene, cfg, window.width, window.height)
    display = DisplaySink(
        window, Overlaid(scene, time_bar(data, cfg, speed)), cfg, screenshots=screenshots,
        screenshot_times=screenshot_times, show_score=show_score,
    )
    if speed <= 1.0:
        return [display]
    return [EveryNth(display, math.ceil(speed - 1e-9), screenshot_times)]


def watch(data, cfg, window, *, speed: float = 1.0, sinks=(), screenshots: str | None = None,
          screenshot_times: tuple[float, ...] = (), show_score: bool = True, clock=None):
    """Replay ``data`` in ``window`` on the wall clock at ``speed``: the display sink first,
    then ``sinks`` (a motion publisher, ...). Returns the loop's ``Outcome``; screenshots are
    in ``outcome.timing['screenshots']``."""
    from app.clock import WallClock
    from app.commands.run import warm_up
    from plant.helicopter import Plant
    from sessions.replay import replay_duration_s, replay_run

    shown = display_sinks(cfg, data, window, speed=speed, screenshots=screenshots,
                          screenshot_times=screenshot_times, show_score=show_score)
    display = getattr(shown[0], "sink", shown[0])
    plant = Plant.from_config(cfg)
    warm_up(plant, None, display.scene, window.canvas)  # fonts and kernels before tick 0
    clock = clock or WallClock(
        cfg.timing.rate_hz, speed=speed, capacity=cfg.timing.ticks(replay_duration_s(data))
    )
    outcome = replay_run(data, clock, [*shown, *sinks], config=cfg, plant=plant,
                         meta={"speed": speed})
    outcome.timing["screenshots"] = list(display.saved)
    return outcome


def _verify(args: argparse.Namespace) -> int:
    import sys

    from sessions.replay import verify

    res = verify(args.file)
    for note in res.notes:
        print(f"lrsim replay: warning: {args.file}: {note}", file=sys.stderr)
    if args.json:
        print_json(res.as_dict())
    elif res.ok:
        print(f"{args.file}: verified, {res.ticks} ticks bit-identical "
              f"({' and '.join(res.modes)} re-simulation)")
    elif res.first is not None:
        f = res.first
        print(f"{args.file}: DIFFERS at tick {f.tick}, channel "
              f"{f.channel}: recorded {f.recorded!r}, re-simulated {f.replayed!r} "
              f"({f.mode} re-simulation)")
    else:
        print(f"{args.file}: NOT verified ({'; '.join(res.notes)})")
    return 0 if res.ok else 1


def main(args: argparse.Namespace) -> int:
    import sys

    from app.clock import timing_line
    from app.commands.common import config_from_args
    from app.commands.run import _times, open_window
    from app.errors import UsageError
    from sessions.runfile import read_run

    if not (0.01 <= args.speed <= 100.0):
        raise UsageError(f"--speed {args.speed}: must be within 0.01..100")
    if args.verify:
        if args.motion is not None:
            raise UsageError("--motion: not with --verify (verifying re-simulates headless)")
        return _verify(args)
    local = config_from_args(args, **{"display.scene": args.scene})
    shots = _times(args.screenshot_at) if args.screenshots else ()
    data = read_run(args.file)
    for note in data.notes:
        print(f"lrsim replay: warning: {args.file}: {note}", file=sys.stderr)
    if data.n_ticks == 0:
        raise UsageError(f"{args.file}: no ticks on disk to replay")
    cfg = watch_config(data, local)
    sinks: list = []
    if args.motion is not None:
        from io_devices.motion import MotionPublisher

        sinks.append(MotionPublisher(args.motion or None, cfg))
        if args.speed != 1.0:
            print(f"lrsim replay: note: at x{args.speed:g} the cues change {args.speed:g} times "
                  "as fast as in the run; the bridge's limits shape the platform's motion",
                  file=sys.stderr)
    try:
        window = open_window(cfg, f"lrsim replay {args.file}")
    except BaseException:
        for s in sinks:  # the publisher's socket; nothing was flown
            s.close(None)
        raise
    try:
        outcome = watch(data, cfg, window, speed=args.speed, sinks=sinks,
                        screenshots=args.screenshots, screenshot_times=shots)
    finally:
        window.close()
    summary = {
        "file": args.file,
        "speed": args.speed,
        "ticks": outcome.ticks,
        "recorded_ticks": data.n_ticks,
        "complete": outcome.complete,
        "reason": outcome.reason,
        **outcome.metrics,
        "timing": outcome.timing,
    }
    if args.motion is not None:
        summary["motion"] = motion_counts(outcome.timing)
    if args.json:
        print_json(summary)
    else:
        print(f"replay {outcome.reason}: {outcome.ticks} of {data.n_ticks} ticks "
              f"at x{args.speed:g}")
        print(f"  RMS(e_y) = {outcome.metrics['rms_ey_m']:.4f} m   "
              f"max|e_y| = {outcome.metrics['max_ey_m']:.4f} m")
        print("  " + timing_line(outcome.timing))
        for s in outcome.timing["screenshots"]:
            print(f"  screenshot {s}")
    return 0 if outcome.reason in CLEAN_ENDINGS else 1
