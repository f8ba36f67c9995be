"""``lrsim run --subject ID``: a whole session in the lab, in one window.

The session's decisions (which run is next, its kind and condition, the plateau rule, resume
after a crash) are ``sessions.session.SessionRunner``'s; this module is the lab side: the
trigger screen before each run, the run itself (``app.runs.fly`` in the session's rig:
its window and motion stream; recorded into the session folder), the score screen after it, the
experimenter's keys, one line per run on the terminal and the learning-curve PNG in the
session folder, rewritten after every run.

Keys on the trigger, score and plateau screens: P pause (until P again), R repeat the last
run (it is excluded from the counts; its file stays), Q or Esc end the session (saved,
exit 0); on the plateau screen Y starts the measurement runs and N trains on. Esc during a
run stops that run (recorded as aborted) and the same kind of run comes next.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from app.config import Config
from app.errors import UsageError
from sessions.summary import CURVE_PNG


class Session:
    """One sitting: the runner, the window, the motion stream and the experimenter's keys."""

    def __init__(self, args: argparse.Namespace, cfg: Config) -> None:
        from app.runs import Rig
        from sessions.session import SessionRunner, check_subject, load_protocol

        self.args = args
        self.cfg = cfg
        protocol = load_protocol(args.protocol, cfg) if args.protocol else None
        check_subject(args.subject)
        from sessions.outputs import check_folder

        check_folder(args.data or "data", "data folder")  # a file in the way: one line
        # Before the runner writes anything: a bad endpoint must not leave an empty session.
        self.rig = Rig.open(cfg, window=False, motion=args.motion, lsl=args.lsl,
                            rt_priority=getattr(args, "rt_priority", None))
        try:
            self.runner = SessionRunner(
                args.data or "data",
                args.subject,
                protocol=protocol,
                protocol_file=args.protocol,
                session=args.session,
                config=cfg,
            )
        except BaseException:
            self.rig.close()
            raise

    @property
    def window(self):
        return self.rig.window

    # ------------------------------------------------------------------ screens & keys
    def _keys(self, **extra: str) -> dict[int, str]:
        pg = self.window.pygame
        keys = {pg.K_p: "pause", pg.K_r: "repeat", pg.K_q: "abort", pg.K_ESCAPE: "abort"}
        keys.update({getattr(pg, f"K_{k}"): v for k, v in extra.items()})
        return keys

    def ask(self, screen: str, draw, seconds: float = math.inf, *, trigger: str | None = None,
            info: dict | None = None, refresh=None, **extra: str) -> str:
        """A session screen with the operator keys; P pauses it (the paused screen holds
        until P again). Returns the answer; a closed window counts as "abort". ``refresh``:
        see ``Window.ask``."""
        from scenes import overlay

        keys = self._keys(**extra)
        while True:
            ans = self.window.ask(draw, keys, seconds, trigger=trigger, screen=screen,
                                  info=info, refresh=refresh)
            if ans == "pause":
                print("  paused (P to continue, Q to end the session)", flush=True)
                pg = self.window.pygame
                again = self.window.ask(
                    overlay.draw_paused,
                    {pg.K_p: "resume", pg.K_q: "abort", pg.K_ESCAPE: "abort"},
                    screen="paused", info=info,
                )
                if again != "resume":
                    return "abort"
                print("  resumed", flush=True)
                if screen == "score":
                    return "timeout"  # the score has been seen: on to the next run
                continue
            return "abort" if ans == "quit" else ans

    def platform(self) -> tuple[str, str]:
        """The motion platform's state for the trigger screen and the console: the bridge's
        state (PARKED, ENGAGING, TRACKING, FADING, FAULT) asked now on its control socket
        (or heard on its status stream, ``motion.status``),
        "no answer" when it does not answer within 0.25 s, "no motion" without --motion;
        and the line that shows it."""
        if self.rig.motion is None:
            return "no motion", "no motion"
        state, reason = self.rig.motion.platform_state(0.25)
        return self._platform_line(state, reason)

    def _platform_line(self, state: str | None, reason: str) -> tuple[str, str]:
        from io_devices.motion import status_where

        if state is None:
            return "no answer", (f"platform: no answer from the bridge on "
                                 f"{status_where(self.cfg)}")
        if state == "FAULT":
            return state, f"platform FAULT ({reason}): reset it at the bridge"
        return state, f"platform {state}"

    def platform_watch(self, shown: list[str]):
        """The trigger screen's ``refresh``: the bridge's state asked about 4 times a second
        without ever waiting (one request in flight, ``PlatformLink.poll``), so the
        experimenter sees ENGAGING turn into TRACKING; ``shown[0]`` is the line the screen
        draws. Each change is also a line on the console. None without motion."""
        link = self.rig.motion.link if self.rig.motion is not None else None
        if link is None:
            return None

        def refresh() -> bool:
            if not link.poll(0.25):
                return False
            _, line = self._platform_line(link.state, link.reason)
            if line == shown[0]:
                return False
            shown[0] = line
            print(f"  {line}", flush=True)
            return True

        return refresh

    # ------------------------------------------------------------------ the stick
    def needs_calibration(self) -> bool:
        """A session flown with the joystick is calibrated once, at its start, before its
        first run (a resumed session keeps what session.yaml has, and one whose runs were
        flown uncalibrated stays so: its runs must map the stick alike); ``--no-calibrate``
        uses the config's."""
        r = self.runner
        inputs = {c.input for c in r.protocol.conditions} | {
            r.protocol.training_condition.input}
        return ("joystick" in inputs and r.stick_calibration is None and not r.runs
                and not getattr(self.args, "no_calibrate", False))

    def calibrate_stick(self, overlay) -> str:
        """The move-to-the-stops routine on the session's window: the axis is read about
        60 times a second; space (or Enter, or a click) takes the extremes seen as the stops
        and the last 0.5 s at rest as the centre, stores them in session.yaml (the runs
        apply them, their headers record them); until both stops are reached and the
        stick rests, it says what is missing instead. Q or Esc: "abort"."""
        import time

        from app import display
        from io_devices.joystick import JoystickSource, StickCalibrator
        from io_devices.sdl import PUMP

        cfg = self.cfg
        while True:
            try:
                src = JoystickSource(cfg, index=self.args.joystick, axis=self.args.axis)
                break
            except UsageError as exc:
                print(f"  cannot calibrate the stick: {exc}", flush=True)
                ans = self.ask("device", lambda c, m=str(exc): overlay.draw_message(
                    c, "input device missing", m[:90]), trigger="retry")
                if ans == "abort":
                    return "abort"
        print(f"  stick calibration: joystick {src.index} ({src.name}), axis {src.axis}: "
              "move it to both stops, let it go, then space", flush=True)
        pg = self.window.pygame
        trig_types = {getattr(pg, n) for n in display.TRIGGER_EVENTS}
        trig_keys = {getattr(pg, n) for n in display.TRIGGER_KEYS}
        cal = StickCalibrator()
        message = ""
        PUMP.pump()  # presses from before the screen never answer it
        for fn in list(display.SCREEN_OBSERVERS):
            fn("calibrate", {"joystick": src.index, "axis": src.axis})
        t0 = time.perf_counter()
        try:
            while True:
                done = False
                for e in PUMP.pump():
                    if e.type == pg.QUIT or (e.type == pg.KEYDOWN
                                             and e.key in (pg.K_q, pg.K_ESCAPE)):
                        return "abort"
                    if e.type in trig_types or (e.type == pg.KEYDOWN and e.key in trig_keys):
                        done = True
                a = src.axis_value()
                cal.feed(time.perf_counter() - t0, a)
                if done:
                    try:
                        got = cal.result()
                    except ValueError as exc:
                        message = str(exc)
                        print(f"  calibration not taken: {message}", flush=True)
                    else:
                        self.runner.set_stick_calibration({
                            **got, "joystick": src.index, "name": src.name,
                            "guid": src.guid, "axis": src.axis})
                        print(f"  stick calibrated: stops {got['axis_min']:+.4f} / "
                              f"{got['axis_max']:+.4f}, centre {got['axis_centre']:+.4f} "
                              f"(stored in {self.runner.sidecar.name})", flush=True)
                        return "done"
                overlay.draw_calibration(
                    self.window.canvas, a, cal.lo, cal.hi, message)
                self.window.flip()
                time.sleep(1 / 60)
        finally:
            src.close()

    # ------------------------------------------------------------------ progress
    def progress(self, kind: str) -> str:
        """Where the session stands, for the experimenter's line: the plateau rule while
        training, the count of measurement runs after."""
        r = self.runner
        tr = r.protocol.training
        if kind == "measurement":
            done = len(r.counted("measurement"))
            total = r.protocol.measurement.runs * len(r.protocol.conditions)
            return f"measurement {done}/{total}"
        n = len(r.counted("training"))
        if tr.rule == "fixed":
            return f"training {n}/{tr.runs}"
        st = r.plateau()
        if not st.window or n < tr.runs:
            return f"plateau: {n}/{max(tr.runs, tr.window)} training runs"
        verdict = "REACHED" if st.reached else ("max runs" if st.at_max else "not yet")
        return (f"plateau: spread {st.spread:.1%} of mean {st.mean:.4f} m over the last "
                f"{len(st.window)} (tolerance {st.tolerance:.0%}) {verdict}")

    def plateau_lines(self) -> list[str]:
        st = self.runner.plateau()
        tr = self.runner.protocol.training
        vals = ", ".join(f"{v:.3f}" for v in st.window)
        if st.reached:
            head = f"the last {len(st.window)} training runs are within {st.tolerance:.0%}"
        else:
            head = f"{st.training_runs} training runs (max {tr.max_runs}) without a plateau"
        lines = [head]
        if st.window:
            lines.append(f"RMS(e_y) [m]: {vals}")
            lines.append(f"mean {st.mean:.3f} m, spread {st.spread:.1%}")
        return lines

    def write_curve(self) -> Path | None:
        """Rewrite the learning curve PNG of the session folder (atomically: a viewer that
        reloads it never sees half a file). A curve that cannot be written (a foreign file
        in its place, a full disk) is said in one line: the session goes on."""
        from sessions.summary import session_rows, write_learning_curve

        r = self.runner
        try:
            rows, _ = session_rows(r.dir)
            return write_learning_curve(rows, r.dir / CURVE_PNG,
                                        title=f"sub-{r.subject} ses-{r.session:02d}")
        except UsageError as exc:
            print(f"  learning curve not written: {exc}", flush=True)
            return None

    # ------------------------------------------------------------------ one run
    def spec(self, plan):
        """The run of ``plan`` as the run builder's description: the lab's wall clock and
        window, the condition's input, recorded into the session folder."""
        from app.runs import RunSpec

        c = plan.condition
        return RunSpec(
            plan.config, input=c.input, pilot=c.pilot if c.input == "model" else None,
            joystick=self.args.joystick, axis=self.args.axis, invert=self.args.invert,
            seed=plan.seed, realtime=True, rt_priority=self.args.rt_priority, window=True,
            show_score=False, record=str(plan.path),
            meta={**plan.meta, "input": c.input, "pilot": c.pilot if c.input == "model" else None},
            motion="" if self.rig.motion is not None else None, lsl=self.rig.lsl is not None,
        )

    def fly(self, source, expected: int):
        """The ``fly(plan, path)`` for ``SessionRunner.fly_next``: the lab run, recorded."""
        from app.runs import fly

        def fly_plan(plan, path):
            if plan.number != expected:  # the runner's plan changed under us: never guess
                raise RuntimeError(f"planned run {expected}, runner gave {plan.number}")
            return fly(self.spec(plan), self.rig, source=source)

        return fly_plan

    def repeat(self) -> None:
        last = self.runner.repeat_last()
        if last is None:
            print("  nothing to repeat yet", flush=True)
        else:
            print(f"  run {last['run']} excluded (repeated by the experimenter): "
                  f"the next run takes its place", flush=True)

    # ------------------------------------------------------------------ the session
    def run(self) -> int:
        from app.runs import open_window
        from scenes import overlay

        r = self.runner
        where = r.dir
        print(f"session sub-{r.subject} ses-{r.session:02d} in {where}: protocol "
              f"{r.protocol.name!r}, status {r.status}", flush=True)
        if r.recovered:
            print(f"  recovered after a crash: run(s) {', '.join(map(str, r.recovered))} "
                  "(a torn run counts as aborted)", flush=True)
        try:
            if r.next_plan() is None:
                print(f"  this session is {r.status}; nothing to fly", flush=True)
                return 0
            if self.rig.lsl is not None and self.args.lsl_wait:  # before the trigger screen
                from app.runs import wait_for_lsl

                wait_for_lsl(self.rig.lsl, self.args.lsl_wait)
            self.rig.window = open_window(
                self.cfg, f"lrsim sub-{r.subject} ses-{r.session:02d}")
            if self.rig.motion is not None:
                _preload()
            if self.needs_calibration() and self.calibrate_stick(overlay) == "abort":
                r.abort_session("aborted by the experimenter at the stick's calibration")
                ended = "aborted"
            else:
                ended = self._loop(overlay)
        finally:
            self.rig.close()
        n = len(r.runs)
        if self.args.json:
            from app.commands.common import print_json

            print_json({"session_dir": str(where), "subject": r.subject,
                        "session": r.session, "status": r.status, "runs": r.runs})
            return 0
        if ended == "finished":
            print(f"session finished: {n} runs in {where}", flush=True)
        else:
            print(f"session ended by the experimenter after {n} runs; saved in {where} "
                  "(status aborted)", flush=True)
        return 0

    def _loop(self, overlay) -> str:
        from app.runs import make_source

        r = self.runner
        secs = self.cfg.display.score_seconds
        print(f"{'run':>4}  {'kind':<11} {'RMS(e_y)':>10} {'max|e_y|':>10}  outcome", flush=True)
        while True:
            plan = r.next_plan()
            if plan is None:
                self.window.show(
                    lambda c: overlay.draw_message(c, "Session complete", "thank you"),
                    secs, until_key=True,
                )
                return "finished"
            info = {"run": plan.number, "kind": plan.kind, "condition": plan.condition.name}
            if plan.plateau_pending:
                lines = self.plateau_lines()
                print("  " + "; ".join(lines) + " -- Y: start measurement, N: train on",
                      flush=True)
                ans = self.ask("plateau", lambda c, ls=lines: overlay.draw_plateau(c, ls),
                               info={**info, "reached": r.plateau().reached}, y="yes", n="no")
                if ans == "yes":
                    r.confirm_plateau()
                    print("  plateau confirmed by the experimenter: measurement runs follow",
                          flush=True)
                    continue
                if ans == "repeat":
                    self.repeat()
                    continue
                if ans == "abort":
                    r.abort_session()
                    return "aborted"
                print("  training continues", flush=True)
            cond = plan.condition
            detail = f"condition {cond.name}" if len(r.protocol.conditions) > 1 else ""
            if self.rig.motion is not None:  # the platform engages on this run's start pose
                self.rig.motion.pre_position(plan.config)  # while the subject gets ready
            state, line = self.platform()
            print(f"  run {plan.number} ({plan.kind}, {cond.name}, input {cond.input}): "
                  f"waiting for the trigger / space; {line}", flush=True)
            shown = [line]
            ans = self.ask(
                "trigger",
                lambda c, p=plan, d=detail, ln=shown: overlay.draw_trigger(
                    c, p.number, p.kind, d, platform=ln[0]),
                trigger="start", info={**info, "platform": state},
                refresh=self.platform_watch(shown),
            )
            if ans == "abort":
                r.abort_session()
                return "aborted"
            if ans == "repeat":
                self.repeat()
                continue
            try:
                source = make_source(self.spec(plan))
            except UsageError as exc:  # no joystick (unplugged): say so, wait, try again
                print(f"  cannot start run {plan.number}: {exc}", flush=True)
                ans = self.ask(
                    "device",
                    lambda c, m=str(exc): overlay.draw_message(
                        c, "input device missing", m[:90]),
                    trigger="retry", info=info,
                )
                if ans == "abort":
                    r.abort_session()
                    return "aborted"
                continue
            res = r.fly_next(self.fly(source, plan.number))
            if res is None:
                continue
            _, entry = res
            ok = entry["complete"]
            outcome = "completed" if ok else f"ABORTED ({entry['reason']})"
            verdict = entry.get("verdict")
            if verdict and verdict != "ok":  # the experimenter's console only, never the score
                outcome += f" [timing {verdict.upper()}"
                outcome += ": run repeated]" if (verdict == "invalid"
                                                 and r.protocol.repeat_invalid) else "]"
            print(f"{entry['run']:>4}  {entry['kind']:<11} {_m(entry['rms_ey_m'])} "
                  f"{_m(entry['max_ey_m'])}  {outcome}   {self.progress(entry['kind'])}",
                  flush=True)
            self.write_curve()
            metrics = {"rms_ey_m": _f(entry["rms_ey_m"]), "max_ey_m": _f(entry["max_ey_m"])}
            ans = self.ask(
                "score",
                lambda c, e=entry, m=metrics: overlay.draw_run_score(
                    c, e["run"], e["kind"], m, e["complete"], e["reason"]),
                secs, trigger="next", info={**info, "complete": ok},
            )
            if ans == "abort":
                r.abort_session()
                return "aborted"
            if ans == "repeat":
                self.repeat()


def _preload() -> None:
    """Import now what the screens between runs use (the learning curve's matplotlib): a
    first import holds the interpreter for tens of ms at a time (65 ms measured on a loaded
    machine), which would make the first score screen late (the start pose's stream runs in
    a process of its own and no longer pauses for it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401
    import matplotlib.ticker  # noqa: F401

    import sessions.summary  # noqa: F401


def _f(v) -> float:
    return float(v) if v is not None else math.nan


def _m(v) -> str:
    return f"{v:>8.4f} m" if v is not None else f"{'-':>8}  "


def run_session(args: argparse.Namespace, cfg: Config) -> int:
    return Session(args, cfg).run()
