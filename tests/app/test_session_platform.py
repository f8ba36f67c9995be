"""A session with --motion pre-positions from its first trigger screen: the first run's start
pose streams as soon as the screen is up, the screen refreshes the platform's state while it
waits (ENGAGING, then TRACKING, also on the console), and a trigger pressed once it says
TRACKING starts run 1 without waiting for the platform. Real ``lrsim bridge`` process, real
SDL key events (dummy driver)."""

from __future__ import annotations

import pygame
import yaml
from motion_setup import Bridge

from app import display
from app.cli import main
from io_devices.sdl import PUMP
from sessions.runfile import read_run

LAB_YAML = """\
timing: {duration_s: 1.0, measurement_start_s: 0.2}
display: {score_seconds: 0.2, width: 320, height: 180}
"""
PROTOCOL = """\
name: two-runs
conditions:
  - {name: fb2, input: model, pilot: FB, disturbance_gain: 2.0}
training: {rule: fixed, runs: 1}
measurement: {runs: 1}
"""


def post(key: int) -> None:
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key))


def test_the_first_trigger_screen_engages_the_platform_and_shows_it_tracking(tmp_path, capsys):
    bridge = Bridge(tmp_path, "--platform", "sim")
    lab = tmp_path / "lab.yaml"
    lab.write_text(LAB_YAML + f"bridge: {{control: '{bridge.control}'}}\n")
    proto = tmp_path / "protocol.yaml"
    proto.write_text(PROTOCOL)
    screens: list[tuple[str, dict]] = []
    pumps = [0]
    waiting = [False]

    def on_screen(screen: str, info: dict) -> None:
        screens.append((screen, info))
        if screen == "trigger" and info["run"] == 1:
            waiting[0] = True  # wait for the bridge (below), then the trigger
        elif screen == "trigger":
            post(pygame.K_SPACE)

    tracking_at: list[int] = []

    def on_pump(events) -> None:  # the trigger screen's loop, about 100 times a second
        pumps[0] += 1
        if not waiting[0]:
            return
        if not tracking_at and pumps[0] % 10 == 0 and bridge.status()["state"] == "TRACKING":
            tracking_at.append(pumps[0])
        # the trigger ~0.6 s after the bridge said TRACKING (the screen asks 4 times a
        # second); after 60 s without it, anyway (the asserts below fail then)
        if (tracking_at and pumps[0] >= tracking_at[0] + 60) or pumps[0] > 6000:
            waiting[0] = False
            post(pygame.K_SPACE)

    display.SCREEN_OBSERVERS.append(on_screen)
    PUMP.add(on_pump)
    try:
        rc = main(["run", "--subject", "T1", "--protocol", str(proto), "--data",
                   str(tmp_path / "data"), "--config", str(lab), "--motion", bridge.endpoint])
        assert bridge.terminate() == 0
    finally:
        display.SCREEN_OBSERVERS.remove(on_screen)
        PUMP.remove(on_pump)
        bridge.close()
    out = capsys.readouterr().out
    assert rc == 0, out
    # the console: run 1's screen asked the platform as it appeared, then said each change
    # it saw while it was up, ENGAGING and TRACKING, before run 1 was flown
    head, _, rest = out.partition("waiting for the trigger / space; platform ")
    first_run = rest.index("\n   1  training")
    changes = [ln.strip() for ln in rest[:first_run].splitlines()[1:]
               if ln.strip().startswith("platform ")]
    assert rest.split()[0] in ("PARKED", "ENGAGING"), rest[:200]
    assert changes[-1] == "platform TRACKING" and "platform ENGAGING" in (
        [f"platform {rest.split()[0]}"] + changes), changes
    # run 1 found the platform TRACKING its start pose: no wait for it after the trigger
    ses = next((tmp_path / "data").glob("sub-T1/ses-*"))
    side = yaml.safe_load((ses / "session.yaml").read_text())
    runs = side["runs"]
    assert [r["complete"] for r in runs] == [True, True]
    first = read_run(ses / runs[0]["file"]).footer["timing"]
    assert first["platform_ready_s"] < 0.5, first["platform_ready_s"]
    assert first["platform_states"][0][1] == "TRACKING" and not first["platform_left_tracking"]
    assert first["platform_ready_stream"].startswith(("SCHED_FIFO", "normal"))
