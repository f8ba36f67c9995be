"""The run builder: the one place that turns a description of a run into its clock, source,
sinks and plant, flies it through the one loop (``app.loop.run``) and returns the Outcome.

Every mode goes through ``fly``: ``lrsim headless`` (simulated clock, model pilot),
``lrsim run`` (wall clock, a window, a device or a model), each run of a session (the same,
in the session's window and motion stream), ``lrsim replay`` (the recorded stick, the time
bar over the scene), ``replay --verify`` (``verify``: re-simulation on the simulated clock)
and the benches that fly runs. Commands only turn their arguments into a ``RunSpec`` and
print ``summary``'s result.

What outlives one run (a session's window and motion stream) is a ``Rig``: ``fly`` uses the
rig's window and stream when it has them and opens (and closes) its own otherwise.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from app.clock import SimClock, WallClock, timing_line
from app.loop import Outcome, Sink, Source, run
from sessions.config import Config
from sessions.quality import judge

#: Endings of a watched replay that are not failures.
CLEAN_REPLAY_ENDINGS = ("completed", "stopped by operator", "end of recording")


def _frozen(meta: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(meta or {}))


@dataclass(frozen=True)
class RunSpec:
    """Everything that makes one run. Frozen: a command builds it once from its arguments
    (``dataclasses.replace`` gives a variant, e.g. the next run of a session)."""

    config: Config
    #: A registered input source (``sessions.sources.SOURCES``): joystick, keyboard, mouse,
    #: model or replay.
    input: str = "model"
    pilot: str | None = None  # model: a pilot set of ``config.pilot.sets`` (default pilot.model)
    remnant: bool | None = None  # model: override ``remnant.enabled``
    joystick: int | None = None  # joystick: device index (default input.joystick)
    axis: int | None = None  # joystick: axis (default input.axis)
    invert: bool | None = None  # joystick, keyboard, mouse (default input.invert)
    replay: Any = None  # replay: the recording (``sessions.runfile.RunData``)
    seed: int = 0
    duration_s: float | None = None  # default timing.duration_s (a replay: the recording's)
    realtime: bool = False  # the wall clock (lab, --realtime), else the simulated clock
    speed: float = 1.0  # run seconds per wall second (a replay at --speed X)
    #: SCHED_FIFO priority of a real-time run's tick thread (0: normal priority; None: the
    #: config's ``timing.rt_priority``)
    rt_priority: int | None = None
    window: bool = False  # show the scene in a window (the lab's display sink)
    time_bar: bool = False  # a replay's time bar over the scene
    show_score: bool = True  # the score screen after the run
    record: str | None = None  # record to this .lrrun file (never overwritten)
    meta: Mapping[str, Any] = field(default_factory=lambda: _frozen(None))  # into the header
    motion: str | None = None  # stream motion cues: an endpoint, "" for motion.endpoint
    lsl: bool = False  # stream frames and markers to Lab Streaming Layer (io_devices.lsl)
    lsl_wait_s: float | None = None  # before tick 0: wait this long for both LSL consumers
    screenshots: str | None = None  # folder for PNG frames of the scene
    screenshot_times: tuple[float, ...] = ()
    title: str = "lrsim"  # the window's title

    def __post_init__(self) -> None:
        if not isinstance(self.meta, MappingProxyType):
            object.__setattr__(self, "meta", _frozen(self.meta))
        object.__setattr__(self, "screenshot_times", tuple(self.screenshot_times))
        from app.commands.common import check_seed

        check_seed(self.seed, "seed")

    @property
    def run_duration_s(self) -> float:
        """The length the loop flies: the spec's, a replay's recording, else the config's."""
        if self.duration_s is not None:
            return float(self.duration_s)
        if self.input == "replay" and self.replay is not None:
            from sessions.replay import replay_duration_s

            return replay_duration_s(self.replay)
        return float(self.config.timing.duration_s)


class Rig:
    """What a session keeps across its runs: the window and the motion stream (persistent:
    between runs it holds, ``close`` ends it). A single run's rig is opened and closed by
    ``fly`` itself."""

    def __init__(self, window: Any = None, motion: Any = None, lsl: Any = None) -> None:
        self.window = window
        self.motion = motion
        self.lsl = lsl

    @classmethod
    def open(cls, cfg: Config, *, window: bool = True, motion: str | None = None,
             lsl: bool = False, title: str = "lrsim", rt_priority: int | None = None) -> Rig:
        """The motion stream first (a bad endpoint must stop us before a window opens),
        the LSL outlets, then the window. ``rt_priority``: the runs' (None: the config's),
        also the start pose's stream's between them."""
        rig = cls()
        try:
            if motion is not None:
                from io_devices.motion import MotionPublisher

                rig.motion = MotionPublisher(motion or None, cfg, persistent=True,
                                             rt_priority=rt_priority)
            if lsl:
                from io_devices.lsl import LslStreams

                rig.lsl = LslStreams(cfg.timing.rate_hz)
            if window:
                rig.window = open_window(cfg, title)
        except BaseException:
            rig.close()
            raise
        return rig

    def close(self) -> None:
        try:
            if self.window is not None:
                self.window.close()
        finally:
            self.window = None
            if self.lsl is not None:
                self.lsl.close()
            self.lsl = None
            if self.motion is not None:
                self.motion.shutdown()
            self.motion = None

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_window(cfg: Config, title: str = "lrsim"):
    """The lab's window (size, fullscreen and display index from ``cfg.display``)."""
    from app.display import Window

    return Window(cfg, title)


def make_source(spec: RunSpec) -> Source:
    """The input source of ``spec`` from the source registry; a missing joystick is a
    ``UsageError`` (exit 2)."""
    from sessions.sources import SOURCES

    return SOURCES.get(spec.input).make(
        spec.config, pilot=spec.pilot, remnant=spec.remnant, joystick=spec.joystick,
        axis=spec.axis, invert=spec.invert, replay=spec.replay,
    )


def make_clock(spec: RunSpec):
    """The wall clock of a real-time run (tick k at k/rate, at ``speed``), else the
    simulated clock (as fast as possible)."""
    rate = spec.config.timing.rate_hz
    if not spec.realtime:
        return SimClock(rate)
    prio = spec.config.timing.rt_priority if spec.rt_priority is None else spec.rt_priority
    return WallClock(rate, speed=spec.speed, capacity=spec.config.timing.ticks(
        spec.run_duration_s), realtime_priority=prio)


def make_scene(spec: RunSpec, window):
    """The scene of ``display.scene`` for this window, with a replay's time bar over it."""
    from scenes import make_scene as scene_of

    scene = scene_of(spec.config.display.scene, spec.config, window.width, window.height)
    if spec.time_bar:
        from app.display import time_bar
        from scenes.timebar import Overlaid

        scene = Overlaid(scene, time_bar(spec.replay, spec.config, spec.speed))
    return scene


def _seed(spec: RunSpec) -> int:
    """The seed the loop resets the source with; a replay's stick needs none (its header's
    seed matters only to ``verify``'s model re-simulation)."""
    if spec.input == "replay" and spec.replay is not None:
        from sessions.runfile import SEED_MAX

        seed = spec.replay.run.get("seed")
        ok = isinstance(seed, int) and not isinstance(seed, bool) and 0 <= seed <= SEED_MAX
        return seed if ok else 0
    return spec.seed


def recorded_seed(data) -> int:
    """The seed a model-pilot run was recorded with, as its header says; a header whose
    seed is not one (text, negative, 2**64 or more) is a UsageError: re-simulating it with
    another seed would report a false difference."""
    from app.commands.common import check_seed

    return check_seed(data.run.get("seed"), f"{data.path}: the header's seed")


def _meta(spec: RunSpec) -> dict:
    meta = dict(spec.meta)
    if spec.input == "replay" and spec.replay is not None:
        meta = {"replay_of": spec.replay.path, **({"speed": spec.speed} if spec.window else {}),
                **meta}
    return meta


def fly(spec: RunSpec, rig: Rig | None = None, *, source: Source | None = None,
        scene: Any = None, sinks: Sequence[Sink] = (), clock: Any = None) -> Outcome:
    """Fly the run of ``spec`` and return its Outcome (the display's screenshots are in
    ``outcome.timing['screenshots']``).

    Sinks, in order: the motion stream (its cue leaves before the frame is drawn), the
    display, the recorder, then ``sinks``. ``source``, ``scene`` and ``clock`` replace the
    ones the spec names (tools and tests that bring their own, e.g. a virtual joystick);
    a source passed in is closed by the loop like one made here."""
    own: list = []  # what this call opened and must close
    made: list[Sink] = []
    try:
        # First the recorder: an existing file is refused at once (exit 2) and stays as is.
        recorder = None
        if spec.record is not None:
            from sessions.recorder import Recorder

            recorder = Recorder(spec.record)
        # The source next: a missing joystick must stop us before a window opens.
        if source is None:
            source = make_source(spec)
        rig = rig or Rig()
        publisher = None
        if spec.motion is not None:  # the rig's persistent stream, else one for this run
            if rig.motion is not None:
                publisher = rig.motion
            else:
                from io_devices.motion import MotionPublisher

                publisher = MotionPublisher(spec.motion or None, spec.config,
                                            rt_priority=spec.rt_priority)
            made.append(publisher)
        if spec.lsl:  # the rig's outlets (a session's), else this run's own
            from io_devices.lsl import LslSink, LslStreams

            if rig.lsl is None:
                rig_lsl = LslStreams(spec.config.timing.rate_hz)
                own.append(rig_lsl)
            else:
                rig_lsl = rig.lsl
            made.append(LslSink(rig_lsl))
            if spec.lsl_wait_s:
                wait_for_lsl(rig_lsl, spec.lsl_wait_s)
        display = None
        if spec.window:
            if rig.window is None:
                rig_window = open_window(spec.config, spec.title)
                own.append(rig_window)
            else:
                rig_window = rig.window
            display = _display_sink(spec, rig_window, scene)
            made.append(display)
        if recorder is not None:
            made.append(recorder)
        share = None
        if spec.input == "model":  # var(remnant)/var(u) over the window, a measure of the run
            from pilot_models.remnant import RemnantShare

            share = RemnantShare()
            made.append(share)
    except BaseException:
        for s in made:
            if s is not getattr(rig, "motion", None):
                try:
                    s.close(None)
                except Exception:  # noqa: BLE001 - the first error is the one to report
                    pass
        if source is not None:
            source.close()  # it stops listening to the window's events
        for w in own:
            w.close()
        raise
    try:
        if publisher is not None:  # the platform at the run's start pose before tick 0
            try:
                # the compiled kernels first (loading them holds the interpreter for
                # seconds on a busy machine; the start pose streams from a process of its
                # own, so this only keeps the wait for TRACKING honest)
                _warm(spec.config, source)
                publisher.prepare(spec.config, spec.config.motion.ready_timeout_s)
            except BaseException:
                if publisher is not rig.motion:
                    publisher.shutdown()
                source.close()
                raise
        def loop() -> Outcome:
            return run(
                spec.config, clock or make_clock(spec), source, [*made, *sinks],
                seed=_seed(spec), duration_s=spec.run_duration_s, meta=_meta(spec),
                judge=lambda timing, ticks: judge(timing, spec.config.quality, ticks=ticks,
                                                  motion=spec.motion is not None),
            )

        # with a window: the loop on a tick thread of its own, the window's half of the
        # display here, on the thread that owns the window (app.display.DisplaySink)
        shown = getattr(display, "sink", display)
        outcome = shown.present_while(loop) if shown is not None else loop()
    finally:
        for w in own:
            w.close()
    if share is not None:
        outcome.metrics["var_remnant_over_var_u"] = share.ratio()
    outcome.timing["screenshots"] = list(shown.saved) if shown is not None else []
    return outcome


def _warm(config: Config, source: Source) -> None:
    """The loop's warm-up (app/loop.py ``warm_up``) ahead of the run; the loop's own then
    finds every kernel loaded."""
    import numpy as np

    from app.loop import warm_up
    from plant import channels as ch
    from plant.helicopter import Plant

    warm_up(Plant.from_config(config), source, np.zeros((4, ch.N_CHANNELS)))


def wait_for_lsl(streams, seconds: float) -> bool:
    """Hold the start until LabRecorder (or any inlet) consumes both LSL streams, at most
    ``seconds``; says on stderr what it waits for and how it ended."""
    if streams.consumers():
        return True
    print(f"lrsim: waiting up to {seconds:g} s for LSL consumers of 'lrsim' and "
          "'lrsim-markers' (LabRecorder: select both)", file=sys.stderr, flush=True)
    ok = streams.wait_for_consumers(seconds)
    print("lrsim: LSL streams consumed, starting" if ok else
          "lrsim: warning: no LSL consumer after the wait; starting anyway", file=sys.stderr,
          flush=True)
    return ok


def _display_sink(spec: RunSpec, window, scene):
    from app.display import DisplaySink, EveryNth

    display = DisplaySink(
        window, scene or make_scene(spec, window), spec.config, screenshots=spec.screenshots,
        screenshot_times=spec.screenshot_times, show_score=spec.show_score,
    )
    if spec.speed > 1.0:  # draw about 100 frames a second whatever the speed
        return EveryNth(display, math.ceil(spec.speed - 1e-9), spec.screenshot_times)
    return display


def watch_config(data, local: Config) -> Config:
    """A recording's configuration with this lab's ``display``, ``motion`` and ``bridge``
    sections: the physics are the recorded ones, the window and the bridge belong to where it
    is watched."""
    return dataclasses.replace(data.config, display=local.display, motion=local.motion,
                               bridge=local.bridge)


# ----------------------------------------------------------------------------- verify


def verify(path):
    """Re-simulate a recorded run and compare it bit for bit (``sessions.replay``): from its
    recorded stick, and for a model-pilot run also with the model pilot and its seed. A torn
    file is verified over the ticks it holds."""
    from sessions.replay import (
        VERIFY_CHANNELS,
        Difference,
        FrameCapture,
        VerifyResult,
        first_difference,
    )
    from sessions.runfile import read_run

    data = read_run(path)
    cfg = data.config
    n = data.n_ticks
    notes = list(data.notes)
    res = VerifyResult(ok=True, path=str(path), ticks=n, modes=[], notes=notes)
    if n == 0:
        res.ok = False
        notes.append("no ticks on disk to verify")
        return res
    cap = FrameCapture(n)
    fly(RunSpec(cfg, input="replay", replay=data), sinks=[cap])
    res.modes.append("stick")
    candidates = []
    if cap.n < n:
        candidates.append(Difference(cap.n, "ticks", float(n), float(cap.n), "stick"))
    d = first_difference(data, cap.frames, min(n, cap.n), VERIFY_CHANNELS, "stick")
    if d is not None:
        candidates.append(d)
    r = data.run
    if r.get("input") == "model":
        seed = recorded_seed(data)
        cap2 = FrameCapture(n)
        fly(RunSpec(cfg, input="model", pilot=r.get("pilot"), remnant=bool(r.get("remnant")),
                    seed=seed, duration_s=n / data.rate_hz), sinks=[cap2])
        res.modes.append("model")
        names = VERIFY_CHANNELS + ("stick",) + (("remnant",) if "remnant" in data.channels
                                                 else ())
        d = first_difference(data, cap2.frames, n, names, "model")
        if d is not None:
            candidates.append(d)
    if candidates:
        res.ok = False
        res.first = min(candidates, key=lambda c: c.tick)
    if any("fails its checksum" in s for s in data.notes):
        res.ok = False
    return res


# ----------------------------------------------------------------------------- results


def summary(spec: RunSpec, outcome: Outcome) -> dict:
    """The result of a run as one JSON-able map, the same keys for every mode (plus the
    mode's own: a model pilot's set and disturbance, a replay's file and speed)."""
    cfg = spec.config
    source = outcome.source
    out: dict[str, Any] = {}
    if spec.input == "model":
        pilot = source.get("pilot", spec.pilot or cfg.pilot.model)
        remnant = source.get("remnant")
        out.update({
            "pilot": pilot,
            "disturbance_std_deg": cfg.disturbance.gain,
            "disturbance_std_actual_deg": cfg.disturbance.gain * cfg.disturbance.unit_std_deg,
            "remnant": remnant,
            "remnant_intensity": cfg.remnant.intensity,
            "seed": spec.seed,
            "duration_s": spec.run_duration_s,
        })
    if spec.input == "replay" and spec.replay is not None:
        out.update({"file": spec.replay.path, "speed": spec.speed,
                    "recorded_ticks": spec.replay.n_ticks})
    out["input"] = source
    out.update({
        "ticks": outcome.ticks,
        "complete": outcome.complete,
        "reason": outcome.reason,
        **outcome.metrics,
        "measurement_window_s": [cfg.timing.measurement_start_s, spec.run_duration_s],
        "record": spec.record,
    })
    out["verdict"] = outcome.timing.get("verdict")
    out["verdict_reasons"] = outcome.timing.get("verdict_reasons", [])
    if spec.realtime:
        out["timing"] = outcome.timing
    if spec.motion is not None:
        out["motion"] = {k: outcome.timing.get(k)
                         for k in ("motion_sent", "motion_dropped", "motion_connected")}
    return out


def window_warning(spec: RunSpec) -> str | None:
    """A run shorter than its run-in has no measurement window (RMS and max|e_y| are null):
    allowed (a quick trial), but said with the numbers."""
    start = spec.config.timing.measurement_start_s
    if spec.run_duration_s <= start:
        return (f"the run ({spec.run_duration_s:g} s) ends before the measurement window starts "
                f"(timing.measurement_start_s {start:g} s): RMS(e_y) and max|e_y| are null")
    return None


def print_summary(spec: RunSpec, outcome: Outcome, result: dict, *, as_json: bool,
                  file=None) -> None:
    """The one printer of a run's result: one JSON line, or a few lines for a person (a
    warning, e.g. no measurement window, goes to stderr)."""
    from app.commands.common import print_json

    warning = window_warning(spec)
    if warning:
        print(f"lrsim: warning: {warning}", file=sys.stderr)
    if as_json:
        print_json(result)
        return
    out = file or sys.stdout
    cfg = spec.config
    m = outcome.metrics
    if spec.input == "model" and not spec.window:
        rem = "with remnant" if result.get("remnant") else "no remnant"
        print(f"{result['pilot']} pilot, disturbance {cfg.disturbance.gain:g} deg, {rem}, "
              f"seed {spec.seed}: {outcome.ticks} ticks ({spec.run_duration_s:g} s)"
              + ("" if outcome.complete else f", {outcome.reason}"), file=out)
    elif spec.input == "replay":
        print(f"replay {outcome.reason}: {outcome.ticks} of {spec.replay.n_ticks} ticks "
              f"at x{spec.speed:g}", file=out)
    else:
        print(f"run {outcome.reason}: {outcome.ticks} ticks, input {spec.input}", file=out)
    print(f"  RMS(e_y) = {m['rms_ey_m']:.4f} m   max|e_y| = {m['max_ey_m']:.4f} m"
          f"   (window {cfg.timing.measurement_start_s:g}-{spec.run_duration_s:g} s)", file=out)
    if result.get("remnant"):
        print(f"  var(remnant)/var(u) = {m['var_remnant_over_var_u']:.4f} over the window "
              f"(intensity {cfg.remnant.intensity:g} rad^2 s)", file=out)
    if spec.realtime:
        print("  " + timing_line(outcome.timing), file=out)
        v = outcome.timing.get("verdict")
        print(f"  timing verdict: {v}" + (f" ({'; '.join(outcome.timing['verdict_reasons'])})"
                                          if v != "ok" else ""), file=out)
    if spec.record:
        print(f"  recorded to {spec.record}", file=out)
    if spec.motion is not None:
        t = outcome.timing
        print(f"  motion: {t.get('motion_sent')} messages sent, {t.get('motion_dropped')} "
              f"dropped, bridge {'connected' if t.get('motion_connected') else 'NOT connected'}",
              file=out)
    for s in outcome.timing.get("screenshots", []):
        print(f"  screenshot {s}", file=out)
