"""``lrsim latency-test`` flashes on a stick button (SDL's virtual joystick) and on a key, and
reports each flash; the measured figure in the config goes into every run's header."""

from __future__ import annotations

import json
import threading
import time

from app.cli import main


def test_a_button_press_and_a_key_each_flash(tmp_path, capsys):
    import pygame

    from io_devices.sdl import init_pygame
    from io_devices.sdl_virtual import VirtualJoystick

    init_pygame()
    cfgfile = tmp_path / "lab.yaml"
    cfgfile.write_text("display: {width: 320, height: 180}\n")
    with VirtualJoystick(axes=1, buttons=1) as vj:
        def press() -> None:
            time.sleep(0.4)
            vj.set_button(0, True)
            time.sleep(0.3)
            vj.set_button(0, False)
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_SPACE, mod=0))

        th = threading.Thread(target=press)
        th.start()
        rc = main(["latency-test", "--seconds", "1.5", "--config", str(cfgfile), "--json"])
        th.join()
    assert rc == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [e["what"] for e in res["events"]] == ["button", "key"]
    assert res["flashes"] == 2 and all(e["to_flip_ms"] >= 0 for e in res["events"])


def test_the_measured_latency_is_in_every_run_header(tmp_path):
    from sessions.runfile import read_run

    cfgfile = tmp_path / "lab.yaml"
    cfgfile.write_text("display: {measured_latency_ms: 38.5, "
                       "measured_latency_note: 'photodiode, 2026-12-15'}\n")
    rec = tmp_path / "r.lrrun"
    assert main(["headless", "--duration", "1", "--config", str(cfgfile), "--record",
                 str(rec)]) == 0
    d = read_run(rec).header["config"]["display"]
    assert d["measured_latency_ms"] == 38.5 and d["measured_latency_note"].startswith("photo")
