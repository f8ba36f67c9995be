"""``lrsim devices`` and the start screen, through real SDL (virtual joystick, event queue)."""

from __future__ import annotations

import json
import os
import subprocess

from app.runs import open_window
from tests import forkserver

ENV = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", PYTHONPATH=os.getcwd())


def lrsim(*args: str) -> subprocess.CompletedProcess:
    """``python -m app ARGS`` in its own process, forked from a warm server."""
    return forkserver.run(list(args), env=ENV, timeout=60)


def test_devices_lists_the_virtual_stick_and_watches_it():
    p = lrsim("devices", "--virtual", "--json")
    assert p.returncode == 0, p.stderr
    sticks = json.loads(p.stdout.strip().splitlines()[-1])["joysticks"]
    assert len(sticks) == 1 and sticks[0]["axes"] == 2 and sticks[0]["buttons"] == 2
    p = lrsim("devices", "--virtual", "--watch", "1.2")
    lines = [ln for ln in p.stdout.splitlines() if " s  [" in ln]
    assert p.returncode == 0 and len(lines) >= 2
    # the demo sweeps axis 0 with sin(pi t): at about 0.5 s it reads near +1
    values = [float(ln.split("axes ")[1].split()[0]) for ln in lines]
    assert max(values) > 0.9


def test_devices_lists_what_sdl_sees():
    p = lrsim("devices")
    assert p.returncode == 0
    assert "no joysticks found" in p.stdout or p.stdout.startswith("joystick 0: ")


def test_start_screen_waits_for_trigger_or_escape(cfg):
    import pygame

    w = open_window(cfg.replace(**{"display.width": 320, "display.height": 180}))
    try:
        pygame.event.post(pygame.event.Event(pygame.JOYBUTTONDOWN, joy=0, instance_id=0, button=0))
        assert w.wait_start() is True
        pygame.event.post(
            pygame.event.Event(
                pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0, unicode="\x1b", scancode=41
            )
        )
        assert w.wait_start() is False
    finally:
        w.close()
