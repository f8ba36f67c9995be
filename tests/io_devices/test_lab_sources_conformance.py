"""Every input source keeps the one Source protocol of ``app.loop`` (a conformance check
like Gymnasium's env checker), run against the real devices available here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from io_devices.joystick import JoystickSource
from io_devices.keyboard import KeyboardSource, MouseSource
from io_devices.sdl_virtual import VirtualJoystick
from pilot_models.model_pilot import ModelPilot
from plant.helicopter import Plant


def check_source(source, cfg) -> None:
    """The protocol: kind, channels, reset(seed), read(frame) -> finite deflection within
    the stick's travel (rad), describe() -> dict naming the input, close()."""
    assert isinstance(source.kind, str) and source.kind
    assert isinstance(source.channels, tuple)
    assert all(isinstance(c, str) for c in source.channels)
    frame = Plant.from_config(cfg).initial_frame()
    lim = math.radians(cfg.stick.max_deflection_deg) + 1e-12
    for seed in (0, 1):
        source.reset(seed)
        v = [source.read(frame) for _ in range(5)]
        assert all(isinstance(x, float) and math.isfinite(x) for x in v)
        if source.kind != "model":  # a model's wanted u may exceed the stick; the plant clamps
            assert np.all(np.abs(v) <= lim)
    d = source.describe()
    assert isinstance(d, dict) and d["input"] == source.kind
    source.close()


@pytest.mark.parametrize("make", [KeyboardSource, MouseSource, ModelPilot])
def test_sources_conform(cfg, make):
    from io_devices.sdl import init_pygame

    init_pygame()
    check_source(make(cfg), cfg)


def test_joystick_source_conforms(cfg):
    with VirtualJoystick() as vj:
        vj.set_axis(0, 1.0)
        check_source(JoystickSource(cfg, index=vj.device_index), cfg)
