"""The lab's display: one pygame window kept open across runs, and the sink that shows the
scene in it beside the loop, so that no tick waits for a flip.

The window belongs to the thread that opened it (the main thread): SDL's video calls and
SDL_PumpEvents belong there (and on macOS must be on the main thread). During a run the
loop therefore ticks on a thread of its own ("lrsim-tick", the one the clock raises to
SCHED_FIFO) and the main thread presents the newest frame the loop handed over, at the rate
the window can, gathering the system's input between flips (``DisplaySink.present_while``).

The display sink drains SDL's event queue once per tick after handing its frame over
(``io_devices.sdl.PUMP``), and listens to the pump whoever drains it: Esc or closing the
window stops the run ("stopped by operator") even when the joystick source's own drain,
right before it reads the axis, is the one that took the key. The joystick source hears its
unplug event from the same pump, the keyboard and mouse sources their key and pointer
events. Those two therefore see the input as of the end of the previous tick (the
joystick updates SDL's joystick state and drains again to read).
"""

from __future__ import annotations

import contextlib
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
        refresh: Callable[[], bool] | None = None,
    ) -> str:
        """Draw a still screen and wait for an answer: ``keys`` maps pygame key codes to
        answers, a trigger press (joystick button, click, space, Enter, unless those keys are
        in ``keys``) answers ``trigger`` if given; closing the window answers "quit", the end
        of ``seconds`` "timeout". Events that arrived before the screen (keys pressed during
        the run) are dropped first, so a stale press never answers a question. ``refresh``
        is called about 100 times a second between the event checks and must never block;
        when it returns True the screen is drawn again (e.g. the platform's state)."""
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
            if refresh is not None and refresh():
                draw(self.canvas)
                self.flip()
            time.sleep(0.01)

    def close(self) -> None:
        if self.open:
            self.pygame.display.quit()
            self.open = False


class DisplaySink(SinkBase):
    """The lab's display, in two halves on two threads, so that no tick ever waits for a
    flip (in a real X11 window a 1280x720 flip costs 5-8 ms, under SCHED_FIFO more: the loop
    then starves the X server its own flip waits for).

    The tick's half (``start``, ``on_frame``, ``stats``, ``close``: the loop's thread) only
    hands frames over: a copy of the newest into a one-frame slot, the screenshot ticks' into
    a queue of their own, and it raises the operator's stop (Esc, the window closed) or an
    error of the other half in the loop. The window's half (``prepare``, ``serve``,
    ``finish``: the thread that owns the window, where SDL wants its video and event calls)
    presents the newest frame at the rate the window can, pumps the events and records for
    every flip the tick it showed, how old its frame was (handed over -> flip returned:
    ``frame_age_*``) and the time from that tick's stick read to the flip's return
    (``input_to_flip_*``). ``present_while`` runs the loop on a thread of its own and this
    half on the caller's. Drawing is a sink that listens to frames: with no window half
    running, frames are handed over and nobody draws them.

    ``display.draw_every`` 2 hands over the even ticks only; 0 or 1 every tick (the display
    still shows only the newest, at its own rate). ``display.visual_delay_ms`` hands over the
    state of tick k - delay at tick k.
    """

    #: The window's half pumps the events at least this often while no frame comes.
    PUMP_S = 0.005
    #: A draw starts only this much more than its expected cost before the next tick is
    #: due, else just after that tick (``_clear_of_the_tick``).
    GUARD_S = 0.0005
    AFTER_S = 0.0003
    #: The interpreter's switch interval while the two halves share it: a tick that wakes
    #: while the display runs Python gets the interpreter within about this long (the
    #: default 5 ms would make it that late).
    SWITCH_INTERVAL_S = 0.0002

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
        import threading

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
        self.draw_every = max(1, cfg.display.draw_every)
        self.saved: list[str] = []
        self.clock = None
        self.delay = 0
        self._cv = threading.Condition()
        self._newest: tuple | None = None  # (seq, k, state frame, wall of k, handed at)
        self._seq = 0
        self._shown_seq = 0
        self._shot_queue: list[tuple[int, np.ndarray]] = []
        self._pending_shots: list[tuple[float, object]] = []
        self._stop: BaseException | None = None  # raised in the loop at its next frame
        self._stop_asked = False
        # the run's count is taken (``stats``): no flip after it, so that the footer's
        # frames_presented is every flip of the run; a flip under way is waited for
        self._counted = False
        self._presenting = False
        self._outcome: Outcome | None = None
        self._listening = False
        self._inline = False
        self._fifo = None
        self._prio_set = False
        self.draw_priority = "normal"
        self._alloc(1)

    def _alloc(self, n: int) -> None:
        self._ticks = np.zeros(n, dtype=np.int64)
        self._render = np.zeros(n)
        self._age = np.zeros(n)
        self._latency = np.zeros(n)
        self._n = 0
        self._handed = 0
        self._last_k = -1
        self._draw_est = 0.0

    # ------------------------------------------------------------------ the tick's half
    def start(self, run: RunInfo) -> None:
        self._inline = not self._listening
        if self._inline:  # driven with no window half (a sink check): on the window's thread
            self.prepare()
        self.timeline = run.timeline
        self.clock = run.clock
        self._speed = float(getattr(run.clock, "speed", 1.0) or 1.0)
        # a fixed visual delay: frame k shows the state of tick k - delay (the first ticks
        # show the initial state)
        self.delay = int(round(self.cfg.display.visual_delay_ms * 1e-3 * run.timeline.rate_hz))
        self._delayed: list[np.ndarray] = []
        self._shots = {run.timeline.tick_of(t): t for t in self.screenshot_times}
        with self._cv:
            self._alloc(run.timeline.n_ticks + 1)
            self._newest = None
            self._shot_queue = []
        self._pending_shots = []
        self._outcome = None

    def on_frame(self, k: int, frame: np.ndarray) -> None:
        if self._stop is not None:
            raise self._stop
        if self._stop_asked:
            raise RunAborted("stopped by operator")
        shot = k in self._shots
        if self.delay:  # every tick's state is kept, handed over or not: the delay is ticks
            self._delayed.append(frame.copy())
            if len(self._delayed) > self.delay + 1:
                self._delayed.pop(0)
            shown = self._delayed[0]
        else:
            shown = frame
        if shot:
            self._shot_queue.append((k, shown.copy()))
        if k % self.draw_every == 0 or shot:
            item = (k, shown.copy(), float(frame[ch.WALL]), time.perf_counter())
            with self._cv:
                self._seq += 1
                self._newest = (self._seq, *item)
                self._handed += 1
                self._last_k = k
                self._cv.notify()
        self.pump.pump()  # the events so far (on this thread only drained, see io_devices.sdl)
        if self._stop_asked:
            raise RunAborted("stopped by operator")

    def stats(self) -> dict:
        with self._cv:
            self._counted = True
            self._cv.wait_for(lambda: not self._presenting, timeout=0.5)
        n = self._n
        r = self._render[:n] * 1e3
        lat = self._latency[:n] * 1e3 if self.clock is not None else np.zeros(0)
        age = self._age[:n] * 1e3
        wall_s = (self._last_k + 1) * self.timeline.dt / self._speed if self.clock else 0.0
        return {
            "input_to_flip_p50_ms": _pct(lat, 50),
            "input_to_flip_p99_ms": _pct(lat, 99),
            "input_to_flip_max_ms": float(lat.max()) if lat.size else float("nan"),
            "vsync": self.window.vsync,
            "visual_delay_ticks": self.delay,
            "frames_handed": self._handed,
            "frames_presented": n,
            "frames_presented_per_s": n / wall_s if wall_s > 0 else float("nan"),
            "frame_age_p50_ms": _pct(age, 50),
            "frame_age_p99_ms": _pct(age, 99),
            "frame_age_max_ms": float(age.max()) if age.size else float("nan"),
            "render_frames": n,
            "render_p50_ms": _pct(r, 50),
            "render_p99_ms": _pct(r, 99),
            "render_max_ms": float(r.max()) if r.size else float("nan"),
            "draw_every": self.draw_every,
            "display_priority": self.draw_priority,
            "window": [self.window.width, self.window.height],
            "scene": getattr(self.scene, "name", type(self.scene).__name__),
        }

    def close(self, outcome: Outcome) -> None:
        self._outcome = outcome
        with self._cv:
            self._cv.notify()
        if self._inline:
            self.finish()

    # ------------------------------------------------------------------ the window's half
    def prepare(self) -> None:
        """Before the run, on the window's thread: fonts and the scene drawn once off the
        screen (nothing is flipped, so loading them does not make the first ticks late),
        and the operator's Esc listened for."""
        from scenes import overlay
        from scenes.state import SceneState

        self._pygame = self.window.pygame
        self._stop = None
        self._stop_asked = False
        self._counted = False
        self._presenting = False
        self.clock = None  # the run's, once its loop has started (``start``)
        self._prio_set = False
        self._fifo: tuple | None = None
        self.draw_priority = "normal"
        for n in range(1, 6):
            overlay.draw_countdown(self.window.canvas, n)
        self.scene.draw(self.window.canvas, SceneState.from_frame(np.zeros(ch.N_CHANNELS), 5))
        self.pump.add(self._listen)
        self._listening = True

    def _listen(self, events: list) -> None:
        """Every pump's events, not only this sink's own: notes an operator's stop."""
        pygame = self._pygame
        for e in events:
            if e.type == pygame.QUIT or (e.type == pygame.KEYDOWN and e.key == pygame.K_ESCAPE):
                self._stop_asked = True

    def _state(self, frame: np.ndarray):
        from scenes.state import SceneState

        return SceneState.from_frame(frame, self.timeline.countdown(frame[ch.T]))

    def _take(self, timeout: float) -> tuple | None:
        """The newest frame not yet shown, waiting at most ``timeout`` for one."""
        with self._cv:
            if self._newest is None or self._newest[0] == self._shown_seq:
                self._cv.wait(timeout)
            item = self._newest
            if item is None or item[0] == self._shown_seq or self._counted:
                return None
            self._shown_seq = item[0]
            self._presenting = True
            shots, self._shot_queue = self._shot_queue, []
        if shots:
            self._draw_shots(shots)
        return item

    def _draw_shots(self, shots: list) -> None:
        """The screenshot ticks' own states, drawn and kept (not flipped: the screen goes on
        showing the newest frame)."""
        for k, frame in shots:
            self.scene.draw(self.window.canvas, self._state(frame))
            self._pending_shots.append((self._shots[k], self.window.surface.copy()))

    def present(self, item: tuple) -> None:
        """Draw and flip one handed-over frame and record it."""
        _, k, frame, wall, handed = item
        t0 = time.perf_counter()
        self.scene.draw(self.window.canvas, self._state(frame))
        td = time.perf_counter()
        if self.window.vsync:  # a driver may spin for the vertical blank: not under FIFO
            with self._normal_priority():
                self.window.flip()
        else:
            self.window.flip()
        t1 = time.perf_counter()
        # the draw's cost as the guard before the next one sees it: the last draws' worst,
        # slowly forgotten
        self._draw_est = max(td - t0, self._draw_est * 0.95)
        i = self._n
        if i >= self._render.size:  # never: at most one flip per tick handed over
            return
        self._ticks[i] = k
        self._render[i] = t1 - t0
        self._age[i] = t1 - handed
        # from the start of tick k (its stick is read right after it) to the flip's return:
        # what the display adds to the loop's own delay
        c = self.clock
        self._latency[i] = t1 - (c.origin + wall / c.speed) if c is not None else 0.0
        self._n = i + 1

    def presented(self) -> tuple[np.ndarray, np.ndarray]:
        """(tick shown, frame age in s) of every flip of the run, in order."""
        return self._ticks[: self._n].copy(), self._age[: self._n].copy()

    def _clear_of_the_tick(self) -> None:
        """Before drawing: if the next tick is due sooner than a draw takes (drawing holds
        the interpreter, which that tick needs), sleep until just after it and draw its
        newer frame instead. Only where a draw fits well within a tick."""
        c = self.clock
        if c is None or not getattr(c, "realtime", False) or not self._n:
            return
        period = self.timeline.dt / c.speed
        need = self._draw_est + self.GUARD_S
        if need > 0.5 * period:
            return
        now = time.perf_counter()
        left = period - ((now - c.origin) % period)
        if left < need:
            time.sleep(left + self.AFTER_S)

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

    def _raise_priority(self) -> None:
        """The window's thread under SCHED_FIFO ``display.draw_priority`` (below the tick's)
        for the run, once the tick's thread has SCHED_FIFO: a priority ceiling for the
        interpreter lock the two threads share. A display thread at normal priority that is
        preempted while it holds the lock (drawing is Python) keeps the FIFO tick waiting:
        measured beside other load, ticks up to 20 ms late. It takes the CPU only to draw
        (a millisecond or two a frame); in a flip it waits for the X server, which gets the
        CPU meanwhile. With ``display.vsync`` the flip is at normal priority (a GL driver
        may spin for the vertical blank), and it must then take the lock back at normal
        priority: a run with vsync may see that inversion again."""
        self._fifo = None
        c = self.clock
        tick = getattr(c, "priority", "") or ""
        want = int(self.cfg.display.draw_priority)
        if want <= 0 or not tick.startswith("SCHED_FIFO") or not hasattr(os, "sched_setscheduler"):
            self.draw_priority = "normal"
            return
        prio = max(1, min(want, int(tick.split()[1]) - 1))
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        except (OSError, ValueError):
            self.draw_priority = "normal (refused)"
            return
        self._fifo = (prio, old)
        self.draw_priority = f"SCHED_FIFO {prio}" + (" (normal in flips)"
                                                      if self.window.vsync else "")

    def _restore_priority(self) -> None:
        if self._fifo is not None:
            try:
                os.sched_setscheduler(0, self._fifo[1][0], self._fifo[1][1])
            except OSError:
                pass
            self._fifo = None

    @contextlib.contextmanager
    def _normal_priority(self):
        fifo = self._fifo
        if fifo is None:
            yield
            return
        os.sched_setscheduler(0, fifo[1][0], fifo[1][1])
        try:
            yield
        finally:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo[0]))

    def serve(self, running: Callable[[], bool],
              interrupted: Callable[[], None] | None = None) -> None:
        """The window's half while ``running()``: the newest frame at the rate the window
        can, the events pumped between flips; then the frames still waiting (screenshots).
        ``interrupted()`` raises a signal caught meanwhile, here, between frames
        (``Endings(polled=True)``)."""
        try:
            while True:
                if interrupted is not None:
                    interrupted()
                if not self._prio_set and self.clock is not None:
                    self._prio_set = True  # the tick's clock has its priority by now
                    self._raise_priority()
                alive = running()
                if alive:
                    self._clear_of_the_tick()
                item = self._take(self.PUMP_S if alive else 0.0)
                if item is not None:
                    try:
                        self.present(item)
                    finally:
                        with self._cv:
                            self._presenting = False
                            self._cv.notify_all()
                self.pump.gather()  # the loop's thread drains SDL's queue at its next tick
                if not alive and item is None:
                    break
        except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP (Terminated)
            _release_frames(exc)
            self._stop = _again(exc)
            raise
        except BaseException as exc:  # the scene failed: the loop ends the run with it
            _release_frames(exc)
            self._stop = exc
            raise
        finally:
            self._restore_priority()

    def present_while(self, fly: Callable[[], Outcome]) -> Outcome:
        """Run ``fly`` (the loop) on a thread of its own ("lrsim-tick": the clock raises
        that thread's priority) and the window's half here, on the window's thread; the
        loop's outcome, or its exception raised here. Ctrl-C here stops the loop at its next
        tick as "interrupted"; the score screen follows on this thread."""
        import sys
        import threading

        result: dict = {}

        def tick_thread() -> None:
            try:
                result["outcome"] = fly()
            except BaseException as exc:  # noqa: BLE001 - handed to the window's thread
                result["error"] = exc

        from app.loop import Endings

        self.prepare()
        old_switch = sys.getswitchinterval()
        sys.setswitchinterval(self.SWITCH_INTERVAL_S)
        t = threading.Thread(target=tick_thread, name="lrsim-tick", daemon=True)
        failed: BaseException | None = None
        # SIGTERM, SIGHUP and Ctrl-C come to this thread: they end the run as Ctrl-C does,
        # with the footer written (the loop's own guard is only armed on the main thread);
        # remembered where they land and raised between frames (``Endings(polled=True)``)
        endings = Endings(polled=True)
        try:
            t.start()
            try:
                self.serve(t.is_alive, endings.raise_caught)
            except BaseException as exc:  # noqa: BLE001 - the loop ends first, then raise
                failed = exc
            while t.is_alive():
                t.join(0.1)
                try:
                    endings.raise_caught()
                except KeyboardInterrupt as exc:
                    if self._stop is None:
                        self._stop = _again(exc)
                    failed = failed or exc
        finally:
            endings.restore()
            sys.setswitchinterval(old_switch)
        # the score (or the reason the run ended) as before, unless drawing itself failed
        self.finish(score=failed is None or isinstance(failed, KeyboardInterrupt))
        if "error" in result:
            raise result["error"]
        if failed is not None:
            raise failed
        endings.raise_caught()  # it came as the run ended
        return result["outcome"]

    def finish(self, score: bool = True) -> None:
        """After the run, on the window's thread: the screenshots saved, the operator's keys
        left to the score screen, which follows (``show_score``)."""
        self.pump.remove(self._listen)  # the score screen reads its own keys
        self._listening = False
        with self._cv:
            shots, self._shot_queue = self._shot_queue, []
        if shots and self.window.open:
            self._draw_shots(shots)
        if self.screenshot_dir and self._pending_shots:
            shots, self._pending_shots = self._pending_shots, []
            self._save_shots(shots)
        self._pending_shots = []
        outcome = self._outcome
        if outcome is None or not (score and self.show_score and self.window.open):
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


def _release_frames(exc: BaseException) -> None:
    """Drop the locals of the finished frames an exception from drawing carries. A signal
    that lands inside the raster kernel's call leaves that frame, holding the pixel view of
    the window's surface, in the traceback: the surface stays locked for as long as the
    exception lives, and the message screen that follows could not be drawn ("Surfaces must
    not be locked during blit"). The traceback keeps its file and line numbers."""
    import traceback

    traceback.clear_frames(exc.__traceback__)


def _again(exc: KeyboardInterrupt) -> KeyboardInterrupt:
    """A fresh copy of an interrupt caught on the window's thread, to be raised in the
    loop's: its reason ("interrupted", or "terminated (SIGTERM)") goes into the footer."""
    from app.loop import Terminated

    return Terminated(exc.signum) if isinstance(exc, Terminated) else KeyboardInterrupt()
