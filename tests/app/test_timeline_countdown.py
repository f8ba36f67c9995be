"""The run timeline of SPEC §1."""

from __future__ import annotations

from plant.timeline import Timeline


def test_window_and_ticks(cfg):
    tl = Timeline.from_config(cfg)
    assert tl.n_ticks == 6000 and tl.measurement_start_tick == 500
    assert tl.n_ticks - tl.measurement_start_tick == 5500
    assert Timeline.from_config(cfg, 90.0).n_ticks == 9000


def test_countdown_shows_whole_seconds_left(cfg):
    tl = Timeline.from_config(cfg)
    assert tl.countdown(4.99) == 0
    assert tl.countdown(5.0) == 5
    assert tl.countdown(5.01) == 5
    assert tl.countdown(6.0) == 4
    assert tl.countdown(9.0) == 1
    assert tl.countdown(9.99) == 1
    assert tl.countdown(10.0) == 0  # vanishes at the onset
    assert tl.countdown(20.0) == 0
    assert tl.countdown(30.0) == 5 and tl.countdown(34.5) == 1 and tl.countdown(35.0) == 0
    shown = {tl.countdown(k * 0.01) for k in range(500, 1000)}
    assert shown == {1, 2, 3, 4, 5}


def test_events_at_their_ticks(cfg):
    ev = Timeline.from_config(cfg).events()
    names = {k: [n for n, _ in v] for k, v in ev.items()}
    assert names[500] == ["measurement_start", "countdown_start"]
    assert names[1000] == ["onset"] and names[2500] == ["reposition_end"]
    assert names[3000] == ["countdown_start"] and names[3500] == ["onset"]
    assert names[5000] == ["reposition_end"]
