"""``lrsim run`` as an experimenter uses it: ``--record`` for one run, ``--subject`` for a whole
session in one window (trigger, score, pause, repeat, plateau, abort), ``--motion`` to a real
``lrsim bridge`` process, and resume after kill -9. Keys are real SDL key events posted into
pygame's queue while a session screen is up (``app.display.SCREEN_OBSERVERS`` says which
screen is showing) or, for Esc during a run, after a number of the display's event pumps."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from app import display
from app.cli import main
from io_devices.sdl import PUMP
from sessions.runfile import RunFileError, read_run

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy",
       "SDL_AUDIODRIVER": "dummy"}

# Short runs with a measurement window, a small window, a short score screen.
LAB_YAML = """\
timing: {duration_s: 1.0, measurement_start_s: 0.2}
display: {score_seconds: 0.2, width: 320, height: 180}
"""
PLATEAU_PROTOCOL = """\
name: quick-plateau
conditions:
  - {name: fb2, input: model, pilot: FB, disturbance_gain: 2.0}
training: {rule: plateau, runs: 2, window: 2, tolerance: 0.95, max_runs: 8}
measurement: {runs: 2}
"""
FIXED_PROTOCOL = """\
name: quick-fixed
conditions:
  - {name: rlff4, input: model, pilot: RLFF, disturbance_gain: 4.0, scene: schematic}
training: {rule: fixed, runs: 2}
measurement: {runs: 2}
"""


def post_key(name: str) -> None:
    import pygame

    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=getattr(pygame, name)))


class Operator:
    """Presses keys on the session screens, following a script of (screen, key) steps; a
    step's key None lets the screen time out; "ESC_IN_RUN" starts the run with space and
    presses Esc 30 event pumps (display ticks) later. Out of script: Q (never hangs)."""

    def __init__(self, steps, on_screen=None) -> None:
        self.steps = list(steps)
        self.seen: list[tuple[str, dict]] = []
        self.on_screen = on_screen

    def __call__(self, screen: str, info: dict) -> None:
        self.seen.append((screen, info))
        if self.on_screen:
            self.on_screen(screen, info)
        if not self.steps:
            post_key("K_q")
            return
        want, key = self.steps.pop(0)
        assert screen == want, f"screen {screen} {info}, script expected {want}"
        if key == "ESC_IN_RUN":
            post_key("K_SPACE")
            self._arm_escape(30)
        elif key is not None:
            post_key(key)

    def _arm_escape(self, pumps: int) -> None:
        count = [0]

        def listener(events) -> None:
            count[0] += 1
            if count[0] == pumps:
                post_key("K_ESCAPE")
                PUMP.remove(listener)

        PUMP.add(listener)

    def __enter__(self):
        display.SCREEN_OBSERVERS.append(self)
        return self

    def __exit__(self, *exc) -> None:
        display.SCREEN_OBSERVERS.remove(self)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Bridge:
    """A real ``lrsim bridge`` subprocess (sim platform) logging every tick."""

    YAML = "bridge: {stale_ms: 300.0, max_age_ms: 250.0}\n"

    def __init__(self, tmp: Path) -> None:
        import zmq

        self.endpoint = f"tcp://127.0.0.1:{free_port()}"
        self.control = f"tcp://127.0.0.1:{free_port()}"
        self.log = tmp / "bridge.jsonl"
        cfg = tmp / "bridge.yaml"
        cfg.write_text(self.YAML)
        self.err = open(tmp / "bridge.err", "w")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [PY, "-m", "app", "bridge", "--platform", "sim", "--endpoint", self.endpoint,
             "--control", self.control, "--log", str(self.log), "--config", str(cfg)],
            cwd=ROOT, env=ENV, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=self.err,
        )
        self.ctx = zmq.Context()
        try:
            self._wait_status(20.0)
        except BaseException:
            self.close()
            raise

    def _wait_status(self, timeout: float) -> dict:
        import zmq

        deadline = time.monotonic() + timeout
        while True:
            assert self.proc.poll() is None, (Path(self.err.name).read_text())
            req = self.ctx.socket(zmq.REQ)
            req.setsockopt(zmq.LINGER, 0)
            req.connect(self.control)
            try:
                req.send_string("status")
                if req.poll(500):
                    return json.loads(req.recv())
            finally:
                req.close()
            if time.monotonic() > deadline:
                raise TimeoutError("bridge did not answer")

    def stop(self) -> int:
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(30)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
        self.err.close()
        self.ctx.destroy(linger=0)

    def read_log(self) -> tuple[list[dict], dict]:
        lines = [json.loads(x) for x in self.log.read_text().splitlines() if x.strip()]
        assert lines[0]["kind"] == "header" and lines[-1]["kind"] == "footer"
        return lines[1:-1], lines[-1]


@pytest.fixture()
def lab(tmp_path: Path) -> Path:
    p = tmp_path / "lab.yaml"
    p.write_text(LAB_YAML)
    return p


def session_dir(data: Path, subject: str, n: int = 1) -> Path:
    return data / f"sub-{subject}" / f"ses-{n:02d}"


def curve_points(runs: list[dict]) -> dict[str, list[tuple[int, float, float]]]:
    """What the learning curve must show, from the sidecar's runs: (run, RMS, max) of the
    counted runs by kind, and of the aborted or excluded ones (crosses)."""
    out: dict[str, list[tuple[int, float, float]]] = {
        "training": [], "measurement": [], "aborted / excluded": []}
    for r in runs:
        label = "aborted / excluded" if not r["complete"] or r.get("excluded") else r["kind"]
        out[label].append((r["run"], r["rms_ey_m"], r["max_ey_m"]))
    return out


def test_session_with_operator_keys_plateau_and_motion(tmp_path, lab, capsys,
                                                      check_learning_curve):
    """A whole session in one window: pause, Esc during a run, repeat, the plateau asked and
    first declined (N) then confirmed (Y), two measurement runs; the motion stream of every
    run reaches a real bridge process on one persistent stream."""
    proto = tmp_path / "protocol.yaml"
    proto.write_text(PLATEAU_PROTOCOL)
    data = tmp_path / "data"
    ses = session_dir(data, "S07")
    curve = ses / "learning_curve.png"
    curve_at_score: list[int] = []

    def watch(screen, info):
        if screen == "score":
            curve_at_score.append(curve.stat().st_mtime_ns)

    steps = [
        ("trigger", "K_p"), ("paused", "K_p"),        # pause, resume: the same screen again
        ("trigger", "K_SPACE"), ("score", "K_SPACE"),  # run 1, score skipped with space
        ("trigger", "ESC_IN_RUN"), ("score", None),    # run 2 stopped by Esc: aborted
        ("trigger", "K_SPACE"), ("score", "K_r"),      # run 3, then R: repeat it
        ("trigger", "K_SPACE"), ("score", None),       # run 4 (counts with run 1: plateau)
        ("plateau", "K_n"),                            # train on
        ("trigger", "K_SPACE"), ("score", None),       # run 5
        ("plateau", "K_y"),                            # confirmed
        ("trigger", "K_SPACE"), ("score", None),       # run 6 measurement
        ("trigger", "K_RETURN"), ("score", None),      # run 7 measurement: finished
    ]
    bridge = Bridge(tmp_path)
    lab.write_text(lab.read_text() + f"bridge: {{control: '{bridge.control}'}}\n")
    try:
        with Operator(steps, watch) as op:
            rc = main(["run", "--subject", "S07", "--protocol", str(proto), "--data", str(data),
                       "--config", str(lab), "--motion", bridge.endpoint])
        assert bridge.stop() == 0
    finally:
        bridge.close()
    out = capsys.readouterr().out
    assert rc == 0, out
    assert not op.steps, f"script not used up: {op.steps}"
    assert [i["run"] for s, i in op.seen if s == "trigger"] == [1, 1, 2, 3, 4, 5, 6, 7]
    # the trigger screen (and the console) shows the platform's state, asked as it is shown:
    # before run 1 it has only begun to engage on run 1's start pose (streamed from the
    # first trigger screen on; the key comes at once), then it tracks the next run's start
    # pose between the runs
    seen = [i["platform"] for s, i in op.seen if s == "trigger"]
    assert set(seen[:2]) <= {"PARKED", "ENGAGING"} and seen[2:] == ["TRACKING"] * 6, seen
    assert out.count("waiting for the trigger / space; platform TRACKING") == 6

    side = yaml.safe_load((ses / "session.yaml").read_text())
    assert side["status"] == "finished" and side["subject"] == "S07"
    assert side["plateau"]["confirmed"] is True and side["plateau"]["at_run"] == 5
    runs = side["runs"]
    assert [r["run"] for r in runs] == [1, 2, 3, 4, 5, 6, 7]
    assert [r["kind"] for r in runs] == ["training"] * 5 + ["measurement"] * 2
    assert [r["complete"] for r in runs] == [True, False, True, True, True, True, True]
    assert runs[1]["reason"] == "stopped by operator" and 0 < runs[1]["ticks"] < 100
    assert runs[2]["excluded"] is True and runs[2]["note"] == "repeated by the experimenter"
    assert not any(r.get("excluded") for i, r in enumerate(runs) if i != 2)

    recs = {}
    for r in runs:
        d = read_run(ses / r["file"])
        recs[r["run"]] = d
        assert d.complete == r["complete"] and d.n_ticks == r["ticks"]
        assert d.run["subject"] == "S07" and d.run["session"] == 1 and d.run["run"] == r["run"]
        assert d.run["kind"] == r["kind"] and d.run["condition"] == "fb2"
        assert d.run["input"] == "model" and d.run["pilot"] == "FB"
        assert d.run["seed"] == 1000 + r["run"] and d.config.disturbance.gain == 2.0
        if r["complete"]:
            assert d.n_ticks == 100 and d.footer["reason"] == "completed"
            assert d.metrics()["rms_ey_m"] == pytest.approx(r["rms_ey_m"], rel=1e-12)
            assert d.footer["timing"]["motion_connected"] is True
    assert recs[2].footer["reason"] == "stopped by operator"

    # the experimenter's terminal: one line per run with the numbers of the sidecar
    lines = [ln for ln in out.splitlines() if ln[:4].strip().isdigit()]
    assert len(lines) == 7
    for ln, r in zip(lines, runs):
        f = ln.split()
        assert int(f[0]) == r["run"] and f[1] == r["kind"]
        if r["complete"]:
            assert float(f[2]) == pytest.approx(r["rms_ey_m"], abs=6e-5)
            assert float(f[4]) == pytest.approx(r["max_ey_m"], abs=6e-5)
    assert "ABORTED (stopped by operator)" in lines[1]
    assert "REACHED" in lines[3] and "measurement 2/2" in lines[6]
    assert "session finished: 7 runs" in out
    # the learning curve is rewritten after every run, before its score screen
    assert len(curve_at_score) == 7 and curve_at_score == sorted(set(curve_at_score))
    # ... and shows the session: runs 1, 4, 5 as training, 6 and 7 as measurement, the
    # aborted run 2 and the repeated run 3 as crosses, at the sidecar's RMS and max
    pts = curve_points(runs)
    assert [[p[0] for p in v] for v in pts.values()] == [[1, 4, 5], [6, 7], [2, 3]]
    check_learning_curve(curve, ses, "sub-S07 ses-01", pts)
    assert not list(ses.glob(".*tmp*"))

    # the bridge heard every run of the session as it was flown: group the logged messages
    # by run (seq - tick is constant within a run; seq rises over the whole session)
    ticks, foot = bridge.read_log()
    # (a PUB socket drops silently at its high-water mark if the bridge falls behind)
    assert foot["rejected"] == 0 and foot["valid"] >= 0.8 * sum(r["ticks"] for r in runs)
    # (ready messages, the start pose streamed between runs, all have t = 0: leave them out)
    seen = [(t["seq"], t["msg_t"], t["msg_roll"]) for t in ticks
            if t.get("seq") is not None and t["msg_t"] > 0]
    seqs = [s for s, _, _ in seen]
    assert seqs == sorted(seqs)
    groups: dict[int, list] = {}
    for seq, t, roll in seen:
        k = round(t * 100)
        groups.setdefault(seq - k, []).append((k, roll))
    assert len(groups) == 7
    for (_, got), r in zip(sorted(groups.items()), runs):
        phi = recs[r["run"]].channels["phi"]
        got = [(k, roll) for k, roll in got if k < len(phi)]
        assert len({k for k, _ in got}) > 0.5 * len(phi)  # the bridge ticks at 200 Hz
        assert np.allclose([roll for _, roll in got], [0.5 * phi[k] for k, _ in got],
                           rtol=0, atol=1e-12)
    states = {t["state"] for t in ticks}
    assert "ENGAGING" in states
    # engaged once, before run 1, on its start pose; then TRACKING through every run and
    # every screen between them (the next run's start pose streamed as "ready"), until the
    # session's end fades it to neutral
    first = next(i for i, t in enumerate(ticks) if (t.get("msg_t") or 0) > 0)
    last = max(i for i, t in enumerate(ticks) if t["state"] == "TRACKING")
    assert {t["state"] for t in ticks[first:last + 1]} == {"TRACKING"}
    assert [t["state"] for t in ticks[last + 1:last + 2]] == ["FADING"]
    # (the session's "end" and the test's stop of the bridge arrive within a bridge tick)
    fade = ticks[last + 1].get("event", "")
    assert fade.endswith(("end of stream", "stop requested")), fade


DRIVER = """\
import sys, pygame
from app import display
def press(screen, info):
    if screen == "trigger":
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_SPACE))
display.SCREEN_OBSERVERS.append(press)
from app.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_kill9_mid_session_then_the_same_command_resumes_and_q_ends_it(tmp_path, lab, capsys,
                                                                       check_learning_curve):
    proto = tmp_path / "protocol.yaml"
    proto.write_text(FIXED_PROTOCOL)
    data = tmp_path / "data"
    ses = session_dir(data, "P3")
    args = ["run", "--subject", "P3", "--protocol", str(proto), "--data", str(data),
            "--config", str(lab), "--duration", "2", "--json"]
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    torn = ses / "sub-P3_ses-01_run-002.lrrun"
    proc = subprocess.Popen([PY, str(driver), *args], cwd=ROOT, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            try:
                if torn.exists() and read_run(torn).n_ticks >= 50:
                    break
            except RunFileError:
                pass
            time.sleep(0.05)
        else:
            raise AssertionError("run 2 never reached the disk")
        proc.kill()  # SIGKILL mid-run: no footer, no sidecar update
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        proc.stdout.close()
        proc.stderr.close()
    d2 = read_run(torn)
    assert not d2.complete and d2.footer is None and 50 <= d2.n_ticks < 200
    before = yaml.safe_load((ses / "session.yaml").read_text())
    assert [r["run"] for r in before["runs"]] == [1]

    # the same command: recovers run 2 as aborted, flies run 3, Q on run 4's trigger screen
    steps = [("trigger", "K_SPACE"), ("score", None), ("trigger", "K_q")]
    with Operator(steps) as op:
        assert main(args) == 0
    out = capsys.readouterr().out
    assert not op.steps and [i["run"] for s, i in op.seen if s == "trigger"] == [3, 4]
    assert "recovered after a crash: run(s) 2" in out
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["status"] == "aborted" and summary["session_dir"] == str(ses)
    assert [r["run"] for r in summary["runs"]] == [1, 2, 3]
    side = yaml.safe_load((ses / "session.yaml").read_text())
    assert side["status"] == "aborted" and side["abort_reason"] == "aborted by the experimenter"
    runs = side["runs"]
    assert [(r["run"], r["kind"], r["complete"]) for r in runs] == [
        (1, "training", True), (2, "training", False), (3, "training", True)]
    assert runs[1]["recovered"] is True and "torn" in runs[1]["reason"]
    assert runs[1]["ticks"] == d2.n_ticks
    d3 = read_run(ses / "sub-P3_ses-01_run-003.lrrun")
    assert d3.complete and d3.n_ticks == 200 and d3.run["run"] == 3
    assert d3.run["pilot"] == "RLFF" and d3.config.disturbance.gain == 4.0
    assert d3.config.display.scene == "schematic"
    assert d3.footer["timing"]["scene"] == "schematic"
    assert read_run(torn).n_ticks == d2.n_ticks  # the torn file is kept as it was
    assert not (ses / "sub-P3_ses-01_run-004.lrrun").exists()
    # the curve of the resumed session: runs 1 and 3, the torn run 2 as a cross at the
    # numbers of what reached the disk
    assert runs[1]["rms_ey_m"] == pytest.approx(d2.metrics()["rms_ey_m"], rel=1e-12)
    check_learning_curve(ses / "learning_curve.png", ses, "sub-P3 ses-01", curve_points(runs))
    # an aborted session is closed: the next command opens session 2
    with Operator([("trigger", "K_ESCAPE")]):
        assert main(args) == 0
    assert yaml.safe_load((session_dir(data, "P3", 2) / "session.yaml").read_text())[
        "status"] == "aborted"


def test_record_single_run_then_refuse_an_existing_file(tmp_path, lab, capsys):
    rec = tmp_path / "one.lrrun"
    argv = ["run", "--input", "model", "--pilot", "FB", "--seed", "7", "--duration", "0.5",
            "--config", str(lab), "--record", str(rec), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    d = read_run(rec)
    assert d.complete and d.n_ticks == 50 and out["ticks"] == 50 and out["record"] == str(rec)
    assert d.run["input"] == "model" and d.run["pilot"] == "FB" and d.run["seed"] == 7
    assert np.array_equal(d.channels["e_y"], d.channels["f_t"] - d.channels["y"])
    assert d.metrics()["rms_ey_m"] == pytest.approx(out["rms_ey_m"], rel=1e-12)
    assert "wall" in d.channels and np.all(np.diff(d.channels["wall"]) > 0)
    assert "remnant" in d.channels
    before = rec.read_bytes()
    # again: refused at once, one line, nothing else (no window: pygame is never imported)
    code = ("import sys; from app.cli import main; rc = main(sys.argv[1:]); "
            "print('pygame' in sys.modules, file=sys.stderr); sys.exit(rc)")
    p = subprocess.run([PY, "-c", code, *argv], cwd=ROOT, env=ENV, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2 and p.stdout == ""
    err = p.stderr.strip().splitlines()
    assert err == [f"lrsim run: {rec}: already exists; a recording is never overwritten",
                   "False"]
    assert rec.read_bytes() == before


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["--subject", "S1", "--record", "x.lrrun"], "--record: a session names its own"),
        (["--subject", "S1", "--input", "mouse"], "--input: not with --subject"),
        (["--subject", "S1", "--screenshots", "shots"], "--screenshots: not with --subject"),
        (["--protocol", "p.yaml"], "--protocol: only with --subject"),
        (["--session", "2"], "--session: only with --subject"),
        (["--subject", "Jane Doe"], "never a name"),
        (["--subject", "S1", "--protocol", "/nonexistent/p.yaml"], "no such protocol file"),
        (["--subject", "S1", "--motion", "nonsense://x"], "--motion nonsense://x"),
    ],
)
def test_bad_session_options_exit_2_with_one_line(argv, expect, tmp_path, capsys):
    assert main(["run", "--data", str(tmp_path), *argv] if "--subject" in argv
                else ["run", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expect in err[0]
    assert not list(tmp_path.iterdir())  # nothing was created


STICK_PROTOCOL = """\
name: stick
conditions:
  - {name: stick, input: joystick, disturbance_gain: 4.0}
training: {rule: fixed, runs: 1}
measurement: {runs: 1}
"""


def test_joystick_session_trigger_button_unplug_and_replug(tmp_path, lab, capsys):
    """A real SDL (virtual) stick: its button is the trigger; unplugged mid-run the run is
    aborted ("joystick lost"), the next start says the device is missing, and once it is
    plugged back in the session goes on with it."""
    import math

    from io_devices.sdl_virtual import VirtualJoystick

    proto = tmp_path / "protocol.yaml"
    proto.write_text(STICK_PROTOCOL)
    data = tmp_path / "data"
    sticks = [VirtualJoystick(axes=2, buttons=2)]
    sticks[0].set_axis(0, 0.5)
    index = sticks[0].device_index

    def press_trigger():
        sticks[-1].set_button(0, True)
        released = [False]

        def release(events):  # the next pump has seen the press: let the button go
            if not released[0]:
                released[0] = True
                sticks[-1].set_button(0, False)
                PUMP.remove(release)

        PUMP.add(release)

    def unplug_later(pumps=30):
        count = [0]

        def listener(events):
            count[0] += 1
            if count[0] == pumps:
                sticks[-1].detach()
                PUMP.remove(listener)

        PUMP.add(listener)

    def replug():
        vj = VirtualJoystick(axes=2, buttons=2)
        vj.set_axis(0, 0.5)
        sticks.append(vj)
        post_key("K_SPACE")

    script = [
        ("trigger", lambda: (press_trigger(), unplug_later())),  # run 1: unplugged mid-run
        ("score", None),
        ("trigger", lambda: post_key("K_SPACE")),  # run 2: no stick -> the device screen
        ("device", replug),                        # plugged back in: try again
        ("trigger", press_trigger), ("score", None),  # run 2 with the stick
        ("trigger", press_trigger), ("score", None),  # run 3, measurement: finished
    ]
    seen = []

    def operator(screen, info):
        seen.append((screen, info.get("run")))
        if not script:
            post_key("K_q")
            return
        want, act = script.pop(0)
        assert screen == want, (screen, want, seen)
        if act is not None:
            act()

    display.SCREEN_OBSERVERS.append(operator)
    try:
        rc = main(["run", "--subject", "J1", "--protocol", str(proto), "--data", str(data),
                   "--config", str(lab), "--joystick", str(index), "--no-calibrate"])
    finally:
        display.SCREEN_OBSERVERS.remove(operator)
        for s in sticks:
            s.detach()
    out = capsys.readouterr().out
    assert rc == 0 and not script, out
    assert seen == [("trigger", 1), ("score", 1), ("trigger", 2), ("device", 2),
                    ("trigger", 2), ("score", 2), ("trigger", 3), ("score", 3)]
    assert f"cannot start run 2: --input joystick: no joystick {index}" in out
    ses = session_dir(data, "J1")
    side = yaml.safe_load((ses / "session.yaml").read_text())
    assert side["status"] == "finished"
    assert [(r["run"], r["kind"], r["complete"], r["reason"]) for r in side["runs"]] == [
        (1, "training", False, "joystick lost"), (2, "training", True, "completed"),
        (3, "measurement", True, "completed")]
    half = 16384 / 32767 * math.radians(17.0)  # raw 16384 of 32767 (SDL), of 17 deg
    for r in side["runs"]:
        d = read_run(ses / r["file"])
        assert d.run["input"] == "joystick" and d.run["pilot"] is None
        assert d.run["joystick"] == index and d.run["axis"] == 0
        assert d.n_ticks == r["ticks"] and (d.n_ticks == 100) == r["complete"]
        # The stick was unplugged from inside a pump listener, between a pump and the next
        # read (a real device changes only at a pump): that one read sees a closed stick.
        stick = d.channels["stick"] if r["complete"] else d.channels["stick"][:-1]
        assert np.allclose(stick, half, rtol=1e-12, atol=0)
    assert "ABORTED (joystick lost)" in out
    assert out.count("waiting for the trigger / space; no motion") == 4
    # a session whose runs were flown uncalibrated is never calibrated later (its runs must
    # map the stick alike): resumed without --no-calibrate, no calibration screen
    import argparse

    from app.config import load_config
    from app.lab_session import Session

    args = argparse.Namespace(protocol=None, subject="J1", motion=None, lsl=False,
                              data=str(data), session=1, no_calibrate=False)
    ses_obj = Session(args, load_config())
    try:
        assert ses_obj.runner.runs and not ses_obj.needs_calibration()
    finally:
        ses_obj.rig.close()


def test_a_joystick_session_calibrates_the_stick_at_its_start(tmp_path, lab, capsys):
    """A real SDL (virtual) stick whose travel reads -0.8 .. +0.9 and which rests at +0.05:
    the session's first screen is the calibration; space before the stops are reached is
    refused with the reason; moved to both stops and let go, space stores the stops and the
    centre in session.yaml, and the session's runs apply them (the stick at +0.9 is full
    right deflection, 17 deg) and record them in their headers."""
    import math

    from io_devices.sdl_virtual import VirtualJoystick, axis_to_raw

    proto = tmp_path / "protocol.yaml"
    proto.write_text(STICK_PROTOCOL)
    data = tmp_path / "data"
    vj = VirtualJoystick(axes=2, buttons=2)
    lo, centre, hi = (axis_to_raw(v) / 32767 for v in (-0.8, 0.05, 0.9))
    vj.set_axis(0, 0.05)
    moves = [0.05] * 5 + ["space"] + [-0.4, -0.8, -0.8, -0.2, 0.4, 0.9, 0.9, 0.3] + [
        0.05] * 60 + ["space"]

    def move_stick(events) -> None:  # one step of the routine per event pump (~60 Hz)
        if not moves:
            PUMP.remove(move_stick)
            return
        step = moves.pop(0)
        if step == "space":
            post_key("K_SPACE")
        else:
            vj.set_axis(0, step)

    def stick_at_right_stop() -> None:
        vj.set_axis(0, 0.9)
        post_key("K_SPACE")

    script = [("calibrate", lambda: PUMP.add(move_stick)),
              ("trigger", stick_at_right_stop), ("score", None)]
    seen = []

    def operator(screen, info):
        seen.append(screen)
        if not script:
            post_key("K_q")
            return
        want, act = script.pop(0)
        assert screen == want, (screen, want, seen)
        if act is not None:
            act()

    argv = ["run", "--subject", "C1", "--protocol", str(proto), "--data", str(data),
            "--config", str(lab), "--joystick", str(vj.device_index)]
    display.SCREEN_OBSERVERS.append(operator)
    try:
        rc = main(argv)
        out = capsys.readouterr().out
    finally:
        display.SCREEN_OBSERVERS.remove(operator)
        vj.detach()
    assert rc == 0, out
    assert "calibration not taken: move the stick to its left stop" in out
    assert seen == ["calibrate", "trigger", "score", "trigger"]  # then Q
    ses = session_dir(data, "C1")
    from sessions.session import SessionRunner

    again = SessionRunner(data, "C1", session=1)  # resumed: the calibration is there
    assert again.stick_calibration == yaml.safe_load(
        (ses / "session.yaml").read_text())["stick_calibration"]
    side = yaml.safe_load((ses / "session.yaml").read_text())
    cal = side["stick_calibration"]
    assert (cal["axis_min"], cal["axis_centre"], cal["axis_max"]) == pytest.approx(
        (lo, centre, hi), abs=1e-4)
    assert cal["joystick"] == vj.device_index and cal["axis"] == 0 and cal["measured"]
    d = read_run(ses / side["runs"][0]["file"])
    assert d.config.input.axis_min == cal["axis_min"]
    assert d.config.input.axis_centre == cal["axis_centre"]
    assert d.config.input.axis_max == cal["axis_max"]
    assert np.allclose(d.channels["stick"], math.radians(17.0), rtol=0, atol=1e-9)


def test_stick_calibration_arithmetic():
    """Each side scaled on its own; the routine refuses stops not reached and a stick that
    does not rest, naming the numbers."""
    from io_devices.joystick import StickCalibrator, calibrated

    assert calibrated(0.05, -0.8, 0.05, 0.9) == 0.0
    assert calibrated(0.9, -0.8, 0.05, 0.9) == 1.0 and calibrated(-0.8, -0.8, 0.05, 0.9) == -1.0
    assert calibrated(0.475, -0.8, 0.05, 0.9) == pytest.approx(0.5, abs=1e-12)
    assert calibrated(-0.375, -0.8, 0.05, 0.9) == pytest.approx(-0.5, abs=1e-12)
    assert calibrated(0.99, -0.8, 0.05, 0.9) == 1.0  # beyond the stop: clamped
    assert calibrated(0.3, -1.0, 0.0, 1.0) == 0.3  # the default is the identity
    cal = StickCalibrator()
    for i, a in enumerate([0.0, -0.2] + [0.0] * 7):
        cal.feed(i * 0.1, a)
    with pytest.raises(ValueError, match="left stop, then let it go: it reached -0.200"):
        cal.result()
    for i, a in enumerate([-0.9, 0.95, 0.5, 0.0]):
        cal.feed(1.0 + i * 0.1, a)
    with pytest.raises(ValueError, match="let the stick go"):
        cal.result()
    for i in range(10):
        cal.feed(2.0 + i * 0.1, 0.01)
    assert cal.result() == {"axis_min": -0.9, "axis_centre": 0.01, "axis_max": 0.95}


def test_session_screens_say_what_to_press():
    from scenes import overlay
    from scenes.canvas import RecordingCanvas

    def words(draw, *a) -> list[str]:
        rec = RecordingCanvas(640, 360)
        draw(rec, *a)
        return [c[1] for c in rec.of("text")]

    t = words(overlay.draw_trigger, 3, "measurement", "condition rlff4")
    assert t[:3] == ["Run 3 (measurement)", "press the trigger / space to start run 3",
                     "condition rlff4"] and t[-1] == overlay.OPERATOR_KEYS and len(t) == 4
    t = words(overlay.draw_trigger, 3, "measurement", "", overlay.OPERATOR_KEYS,
              "platform TRACKING")
    assert t == ["Run 3 (measurement)", "press the trigger / space to start run 3",
                 "platform TRACKING", overlay.OPERATOR_KEYS]
    s = words(overlay.draw_run_score, 4, "training", {"rms_ey_m": 0.1234, "max_ey_m": 0.5}, True)
    assert s[0] == "Run 4 (training) complete"
    assert "RMS error  0.12 m" in s and "max error  0.50 m" in s
    a = words(overlay.draw_run_score, 5, "training", {}, False, "joystick lost")
    assert a[:3] == ["joystick lost", "the run was aborted", "Run 5 (training)"]
    p = words(overlay.draw_plateau, ["the last 5 training runs are within 10%"])
    assert "Y start measurement   N continue training" in p
    assert words(overlay.draw_paused)[0] == "Paused"
