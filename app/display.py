"""The lab's display: one pygame window kept open across runs, and the sink that draws the
scene into it every tick (or every other tick if 100 Hz drawing does not fit).

The display sink drains the pygame event queue once per tick after drawing
(``io_devices.sdl.PUMP``), and listens to the pump whoever drains it: Esc or closing the
window stops the run ("stopped by operator") even when the joystick source's own pump, right
before it reads the axis, is the one that took the key. The joystick source hears its unplug
event from the same pump, the
keyboard and mouse sources their key and pointer events. Those two therefore see the input
as of the end of the previous tick, under 10 ms old (the joystick pumps again to read).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable

import numpy as np

from io_devices.sdl import PUMP, EventPump, init_pygame
from plant import channels as ch
from plant.protocols import Outcome, RunAborted, RunInfo, SinkBase

#: Observers of the still screens a session asks on (trigger, score, paused, plateau, ...):
#: called with (screen, info) once the screen is on the window, before any key is read.
#: For tools and tests that follow a session; a test presses keys by posting real SDL events.
SCREEN_OBSERVERS: list[Callable[[str, dict], None]] = []

#: What a trigger press is: a joystick button, a mouse click, space or Enter.
TRIGGER_EVENTS = ("JOYBUTTONDOWN", "MOUSEBUTTONDOWN")
TRIGGER_KEYS = ("K_SPACE", "K_RETURN", "K_KP_ENTER")


def _pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if a.size else float("nan")


class Window:
    """The pygame window (size, fullscreen and display index from the config's ``display``).
    A session opens it once and flies many runs in it."""

    def __init__(self, cfg, title: str = "lrsim") -> None:
        pygame = init_pygame()
        self.pygame = pygame
        d = cfg.display
        n_displays = pygame.display.get_num_displays()
        if d.display_index >= n_displays:
            from app.errors import UsageError

            raise UsageError(
                f"display.display_index {d.display_index}: only {n_displays} display(s)"
            )
        flags = pygame.FULLSCREEN if d.fullscreen else 0
        size = (0, 0) if d.fullscreen else (d.width, d.height)
        self.vsync = bool(d.vsync)
        try:
            self.surface = pygame.display.set_mode(size, flags, display=d.display_index,
                                                   vsync=int(self.vsync))
        except pygame.error:  # no vsync here (a driver without it): say so in the record
            self.vsync = False
            self.surface = pygame.display.set_mode(size, flags, display=d.display_index, vsync=0)
        pygame.display.set_caption(title)
        self.width, self.height = self.surface.get_size()
        from scenes.canvas import SurfaceCanvas

        self.canvas = SurfaceCanvas(self.surface)
        self.open = True

    def flip(self) -> None:
        self.pygame.display.flip()

    def show(self, draw, seconds: float, pump: EventPump = PUMP, until_key: bool = True) -> str:
        """Draw a still screen (``draw(canvas)``) and hold it for ``seconds`` while keeping the
        window responsive; returns "timeout", "key" (any key/trigger, if ``until_key``) or
        "quit" (Esc / window closed)."""
        pygame = self.pygame
        draw(self.canvas)
        self.flip()
        end = time.perf_counter() + seconds
        while True:
            for e in pump.pump():
                if e.type == pygame.QUIT or (e.type == pygame.KEYDOWN and e.key == pygame.K_ESCAPE):
                    return "quit"
                if until_key and e.type in (
                    pygame.KEYDOWN,
                    pygame.JOYBUTTONDOWN,
                    pygame.MOUSEBUTTONDOWN,
                ):
                    return "key"
            if time.perf_counter() >= end:
                return "timeout"
            time.sleep(0.01)

    def wait_start(self, pump: EventPump = PUMP) -> bool:
        """Hold the "press the trigger" screen until a joystick button, a key or a click;
        False if the operator pressed Esc or closed the window."""
        from scenes.overlay import draw_start

        return self.show(draw_start, math.inf, pump) == "key"

    def ask(
        self,
        draw: Callable,
        keys: dict[int, str],
        seconds: float = math.inf,
        *,
        trigger: str | None = None,
        screen: str = "",
        info: dict | None = None,
        pump: EventPump = PUMP,
    ) -> str:
        """Draw a still screen and wait for an answer: ``keys`` maps pygame key codes to
        answers, a trigger press (joystick button, click, space, Enter, unless those keys are
        in ``keys``) answers ``trigger`` if given; closing the window answers "quit", the end
        of ``seconds`` "timeout". Events that arrived before the screen (keys pressed during
        the run) are dropped first, so a stale press never answers a question."""
        pygame = self.pygame
        pump.pump()
        draw(self.canvas)
        self.flip()
        for fn in list(SCREEN_OBSERVERS):
            fn(screen, dict(info or {}))
        trig_types = {getattr(pygame, n) for n in TRIGGER_EVENTS}
        trig_keys = {getattr(pygame, n) for n in TRIGGER_KEYS}
        end = time.perf_counter() + seconds
        while True:
            for e in pump.pump():
                if e.type == pygame.QUIT:
                    return "quit"
                if e.type == pygame.KEYDOWN and e.key in keys:
                    return keys[e.key]
                if trigger is not None and (
                    e.type in trig_types or (e.type == pygame.KEYDOWN and e.key in trig_keys)
                ):
                    return trigger
            if time.perf_counter() >= end:
                return "timeout"
            time.sleep(0.01)

    def close(self) -> None:
        if self.open:
            self.pygame.display.quit()
            self.open = False


class DisplaySink(SinkBase):
    """Draws frame k into the window, measures render time, pumps events, keeps screenshots.

    ``draw_every`` 1 or 2 fixes the drawing rate; 0 (auto) draws every tick and switches to
    every other tick for the rest of the run if the median render time of the first 100
    drawn frames exceeds 40 % of the tick (so drawing can never make ticks late).
    """

    AUTO_FRAMES = 100
    AUTO_BUDGET = 0.4

    def __init__(
        self,
        window: Window,
        scene,
        cfg,
        *,
        screenshots: str | None = None,
        screenshot_times: tuple[float, ...] = (),
        pump: EventPump = PUMP,
        show_score: bool = True,
    ) -> None:
        self.window = window
        self.scene = scene
        self.cfg = cfg
        self.pump = pump
        self.screenshot_dir = screenshots
        if screenshots:  # a file in the way or a read-only folder: before the run, not after
            from sessions.outputs import check_folder

            check_folder(screenshots, "--screenshots folder")
        self.screenshot_times = tuple(screenshot_times)
        self.show_score = show_score
        self.draw_every_cfg = cfg.display.draw_every
        self.saved: list[str] = []
        self._render = np.zeros(0)
        self._latency = np.zeros(0)
        self.clock = None
        self.delay = 0
        self._delayed: list = []
        self._n_render = 0

    def start(self, run: RunInfo) -> None:
        self.timeline = run.timeline
        self.clock = run.clock
        # a fixed visual delay: frame k shows the state of tick k - delay (the first ticks
        # show the initial state)
        self.delay = int(round(self.cfg.display.visual_delay_ms * 1e-3 * run.timeline.rate_hz))
        self._delayed: list = []
        self._latency = np.zeros(run.timeline.n_ticks + 1)
        self.draw_every = self.draw_every_cfg or 1
        self.switched_at: int | None = None
        self._render = np.zeros(run.timeline.n_ticks + 1)
        self._n_render = 0
        self._shots = {run.timeline.tick_of(t): t for t in self.screenshot_times}
        self._pending_shots: list[tuple[float, object]] = []
        self._abort_reason: str | None = None
        self._pygame = self.window.pygame
        self._stop_asked = False
        self._warm_up()
        self.pump.add(self._listen)

    def _warm_up(self) -> None:
        """Draw the countdown digits and one scene frame before the clock starts (off screen:
        nothing is flipped), so loading fonts and caches does not make the first ticks late."""
        from scenes import overlay
        from scenes.state import SceneState

        for n in range(1, 6):
            overlay.draw_countdown(self.window.canvas, n)
        self.scene.draw(self.window.canvas, SceneState.from_frame(np.zeros(ch.N_CHANNELS), 5))

    def _listen(self, events: list) -> None:
        """Every pump's events, not only this sink's own: notes an operator's stop."""
        pygame = self._pygame
        for e in events:
            if e.type == pygame.QUIT or (e.type == pygame.KEYDOWN and e.key == pygame.K_ESCAPE):
                self._stop_asked = True

    def on_event(self, k: int, name: str, data: dict) -> None:
        if name == "abort":
            self._abort_reason = data.get("reason", "")

    def on_frame(self, k: int, frame: np.ndarray) -> None:
        from scenes.state import SceneState

        shot = k in self._shots
        if self.delay:  # every tick's state is kept, drawn or not: the delay is in ticks
            self._delayed.append(SceneState.from_frame(frame,
                                                       self.timeline.countdown(frame[ch.T])))
            if len(self._delayed) > self.delay + 1:
                self._delayed.pop(0)
        if k % self.draw_every == 0 or shot:
            t0 = time.perf_counter()
            if self.delay:  # the state of tick k - delay (the first state until then)
                state = self._delayed[0]
            else:
                state = SceneState.from_frame(frame, self.timeline.countdown(frame[ch.T]))
            self.scene.draw(self.window.canvas, state)
            self.window.flip()
            t1 = time.perf_counter()
            self._render[self._n_render] = t1 - t0
            # from the start of this tick (the stick is read right after it) to the flip's
            # return: what the display adds to the loop's own delay
            c = self.clock
            if c is not None:
                self._latency[self._n_render] = t1 - (c.origin + frame[ch.WALL] / c.speed)
            self._n_render += 1
            if shot:
                self._pending_shots.append((self._shots[k], self.window.surface.copy()))
            if (
                self.draw_every_cfg == 0
                and self.switched_at is None
                and self._n_render == self.AUTO_FRAMES
                and np.median(self._render[: self._n_render]) > self.AUTO_BUDGET * self.timeline.dt
            ):
                self.draw_every = 2
                self.switched_at = k
        self.pump.pump()
        if self._stop_asked:
            raise RunAborted("stopped by operator")

    def render_times(self) -> np.ndarray:
        """Seconds per drawn frame (draw + flip), in order."""
        return self._render[: self._n_render].copy()

    def stats(self) -> dict:
        r = self._render[: self._n_render] * 1e3
        lat = self._latency[: self._n_render] * 1e3 if self.clock is not None else np.zeros(0)
        return {
            "input_to_flip_p50_ms": _pct(lat, 50),
            "input_to_flip_p99_ms": _pct(lat, 99),
            "input_to_flip_max_ms": float(lat.max()) if lat.size else float("nan"),
            "vsync": self.window.vsync,
            "visual_delay_ticks": self.delay,
            "render_frames": int(r.size),
            "render_p50_ms": _pct(r, 50),
            "render_p99_ms": _pct(r, 99),
            "render_max_ms": float(r.max()) if r.size else float("nan"),
            "draw_every": self.draw_every,
            "draw_every_switched_at_tick": self.switched_at,
            "window": [self.window.width, self.window.height],
            "scene": getattr(self.scene, "name", type(self.scene).__name__),
        }

    def _save_shots(self, shots) -> None:
        """Each screenshot encoded in memory, then written under the output rule
        (``sessions.outputs``: atomically, an earlier screenshot replaced, a foreign file
        refused); a full disk is a ``UsageError`` and a shot not on disk is never listed."""
        import io

        from sessions.outputs import Outputs

        rule = Outputs("screenshot", hint="choose another --screenshots folder")
        for t, surf in shots:
            name = os.path.join(
                self.screenshot_dir, f"{getattr(self.scene, 'name', 'scene')}_t{t:06.2f}.png"
            )
            buf = io.BytesIO()
            self._pygame.image.save(surf, buf, name)
            with rule.file(name) as tmp:
                tmp.write_bytes(buf.getvalue())
            self.saved.append(name)

    def close(self, outcome: Outcome) -> None:
        self.pump.remove(self._listen)  # the score screen reads its own keys
        if self.screenshot_dir and self._pending_shots:
            shots, self._pending_shots = self._pending_shots, []
            self._save_shots(shots)
        self._pending_shots = []
        if not self.show_score or not self.window.open:
            return
        from scenes import overlay

        secs = self.cfg.display.score_seconds
        if outcome.complete:
            self.window.show(lambda c: overlay.draw_score(c, outcome.metrics), secs, self.pump)
        else:
            detail = "" if outcome.reason == "stopped by operator" else "the run was aborted"
            self.window.show(
                lambda c: overlay.draw_message(c, outcome.reason, detail), secs, self.pump
            )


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


def time_bar(data, cfg, speed: float = 1.0):
    """The time bar of this recording: the planned length, the onsets and the measurement
    start of its timeline, and where the file ends if it is torn."""
    from plant.timeline import Timeline
    from scenes.timebar import TimeBar
    from sessions.replay import replay_duration_s

    tl = Timeline.from_config(cfg, replay_duration_s(data))
    return TimeBar(
        tl.duration_s, tl.onsets_s, tl.measurement_start_s,
        recorded_s=data.n_ticks / data.rate_hz, speed=speed,
    )
