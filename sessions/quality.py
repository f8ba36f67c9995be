"""Whether a run's timing can be believed: the verdict ``ok`` | ``degraded`` | ``invalid``.

A study is only as good as its worst run, so every run carries a verdict from thresholds in
the config (``quality``): late ticks (a tick that starts more than the clock's late threshold,
2 ms, after its due time), the worst lateness, a display that presented fewer frames a second than
``display_min_fps``,
and a motion stream that was asked for but not connected or lost messages. ``degraded``
says "look at this run", ``invalid`` "do not count it" (a protocol may repeat it). A run on
the simulated clock has no timing to judge: ``ok``; a replay faster than real time
(``--speed`` > 1) is not judged by the display rule (it says so in its reasons).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from plant.config import rng

VERDICTS = ("ok", "degraded", "invalid")


@dataclass(frozen=True)
class Quality:
    """The ``quality`` section: when a run's timing is degraded or invalid."""

    degraded_late_ticks: int = field(default=0, metadata=rng(0))  # more late ticks: degraded
    degraded_max_late_ms: float = field(default=2.0, metadata=rng(0.0))
    invalid_late_fraction: float = field(default=0.01, metadata=rng(0.0, 1.0))
    invalid_max_late_ms: float = field(default=50.0, metadata=rng(0.0))
    # the display presented fewer frames a second than this (it runs beside the loop and
    # shows the newest frame at the rate it can): the verdict ``display_fallback``
    display_min_fps: float = field(default=50.0, metadata=rng(0.0))
    display_fallback: str = field(default="degraded", metadata={"choices": VERDICTS})
    motion_lost: str = field(default="invalid", metadata={"choices": VERDICTS})

    def check(self, prefix: str) -> None:
        if self.invalid_max_late_ms < self.degraded_max_late_ms:
            raise ValueError(f"{prefix}.invalid_max_late_ms: {self.invalid_max_late_ms!r} is "
                             f"below degraded_max_late_ms = {self.degraded_max_late_ms!r}")


def judge(timing: dict, q: Quality, *, ticks: int, motion: bool = False) -> dict:
    """``verdict`` and ``verdict_reasons`` (each with its number) of a run's timing record."""
    if timing.get("clock") != "wall":
        return {"verdict": "ok", "verdict_reasons": ["simulated clock: no timing to judge"]}
    worst = 0
    reasons: list[str] = []

    def say(level: str, why: str) -> None:
        nonlocal worst
        worst = max(worst, VERDICTS.index(level))
        reasons.append(f"{level}: {why}")

    late = int(timing.get("late_ticks") or 0)
    max_late = float(timing.get("lateness_max_ms") or 0.0)
    if ticks and late > q.invalid_late_fraction * ticks:
        say("invalid", f"{late} late ticks of {ticks} (more than "
                       f"{q.invalid_late_fraction:.1%})")
    elif late > q.degraded_late_ticks:
        say("degraded", f"{late} late ticks of {ticks}")
    if max_late > q.invalid_max_late_ms:
        say("invalid", f"a tick {max_late:.1f} ms late (limit {q.invalid_max_late_ms:g} ms)")
    elif max_late > q.degraded_max_late_ms:
        say("degraded", f"a tick {max_late:.1f} ms late (limit {q.degraded_max_late_ms:g} ms)")
    fps = timing.get("frames_presented_per_s")
    speed = float(timing.get("speed") or 1.0)
    # slower than real time (a replay at 0.25x) the loop hands over only rate x speed frames
    # a second: the same share of them is asked for, not 50 of 25
    limit = q.display_min_fps * min(speed, 1.0)
    if fps is not None and speed > 1.0:
        # a replay faster than real time: its loop runs 100 x speed ticks a second beside
        # the window (at 20x about 33 frames a second are shown); nobody is measured by
        # what it shows, so the rule for a subject's display does not apply
        reasons.append(f"display not judged: a replay at {speed:g}x real time "
                       f"({fps:.1f} frames a second)")
    elif fps is not None and q.display_fallback != "ok" and not fps >= limit:
        at = f" at {speed:g}x real time" if speed < 1.0 else ""
        say(q.display_fallback, f"the display presented {fps:.1f} frames a second{at} "
                                f"({timing.get('frames_presented')} frames; limit "
                                f"{limit:g})")
    if motion and q.motion_lost != "ok":
        if not timing.get("motion_connected"):
            say(q.motion_lost, "the motion bridge was not connected")
        elif int(timing.get("motion_dropped") or 0) > 0:
            say(q.motion_lost, f"{timing['motion_dropped']} motion messages dropped")
        if timing.get("platform_left_tracking"):
            left = [s for s in timing.get("platform_states") or [] if s[1] != "TRACKING"]
            first = f" at tick {left[0][0]} ({left[0][1]}: {left[0][2]})" if left else ""
            say(q.motion_lost, f"the platform left TRACKING{first}")
    return {"verdict": VERDICTS[worst], "verdict_reasons": reasons}
