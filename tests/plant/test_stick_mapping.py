"""Stick mapping of SPEC §5, shared by every input."""

from __future__ import annotations

import math

import pytest

from plant.stick import StickMapping


def test_axis_to_u(cfg):
    m = StickMapping.from_config(cfg)
    assert m.axis_to_deflection(0.5) == pytest.approx(math.radians(8.5))
    assert m.axis_to_deflection(1.7) == pytest.approx(math.radians(17.0))
    assert m.axis_to_deflection(0.5, invert=True) == pytest.approx(-math.radians(8.5))
    assert m.axis_to_deflection(float("nan")) == 0.0
    assert m.deflection_to_u(m.axis_to_deflection(1.0)) == pytest.approx(0.8901179, abs=1e-7)
    assert m.u_max == pytest.approx(0.8901179, abs=1e-7)
    assert m.deflection_to_u(5.0) == m.u_max
    assert m.u_to_deflection(0.3) * cfg.stick.gain == pytest.approx(0.3)


def test_dead_zone_keeps_full_travel(cfg):
    m = StickMapping.from_config(cfg)
    assert m.axis_to_deflection(0.05, dead_zone=0.1) == 0.0
    assert m.axis_to_deflection(1.0, dead_zone=0.1) == pytest.approx(m.max_deflection_rad)
    assert m.axis_to_deflection(-0.55, dead_zone=0.1) == pytest.approx(-0.5 * m.max_deflection_rad)
