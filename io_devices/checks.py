"""Conformance check of a motion-platform back-end, for anyone who adds one:
``check_platform(platform)`` commands a short move and a return through every bridge state
and raises ``ConformanceError`` when the back-end lacks a method, fails, or reports a pose
that is not finite. The tests run it over every entry of ``io_devices.platforms.PLATFORMS``."""

from __future__ import annotations

import math
from typing import Any

from io_devices.bridge_core import STATES, TickOut
from plant.checks import ConformanceError


def check_platform(platform: Any, dt: float = 0.005, ticks: int = 200) -> None:
    """``name``; ``command(tick, stamp_ns, TickOut)`` once per bridge tick; ``feedback()`` ->
    None or a dict of finite floats; ``stats()`` -> a dict with text keys; ``close()``."""
    name = getattr(platform, "name", None)
    if not (isinstance(name, str) and name):
        raise ConformanceError(f"name: {name!r} is not a name")
    for hook in ("command", "feedback", "stats", "close"):
        if not callable(getattr(platform, hook, None)):
            raise ConformanceError(f"{hook}: missing")
    for k in range(ticks):
        t = k * dt
        s = math.sin(math.pi * k / ticks) ** 2
        out = TickOut(t=t, state=STATES[k * len(STATES) // ticks], roll=0.05 * s, roll_rate=0.0,
                      roll_acc=0.0, lateral=0.5 * s, lateral_vel=0.0, lateral_acc=0.0,
                      roll_cmd=0.05 * s, lateral_cmd=0.5 * s, msg_roll=None, msg_lateral=None,
                      msg_t=None, seq=None)
        platform.command(k, int(t * 1e9), out)
        fb = platform.feedback()
        if fb is not None:
            if not isinstance(fb, dict):
                raise ConformanceError(f"feedback: returned {type(fb).__name__}, not a dict")
            bad = {key: v for key, v in fb.items() if not (isinstance(v, float)
                                                           and math.isfinite(v))}
            if bad:
                raise ConformanceError(f"feedback: not finite floats: {bad}")
    st = platform.stats()
    if not (isinstance(st, dict) and all(isinstance(key, str) for key in st)):
        raise ConformanceError(f"stats: returned {st!r}, not a dict with text keys")
    platform.close()
