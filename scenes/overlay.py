"""Text over or instead of a scene: the countdown, the score, the start and message screens.

The countdown sits high in the sky, centred: the poles and circles are below the horizon,
so it never hides the hover references (SPEC §11).
"""

from __future__ import annotations

import math

from scenes.canvas import Canvas

TEXT = (255, 255, 255)
SHADOW = (10, 20, 40)
BACKDROP = (18, 26, 38)
ACCENT = (255, 214, 90)
WARN = (255, 110, 90)

#: Countdown centre as fractions of the window (the top of the sky).
COUNTDOWN_POS = (0.5, 0.11)


def countdown_size(canvas: Canvas) -> int:
    return max(16, int(canvas.height * 0.12))


def draw_countdown(canvas: Canvas, seconds: int) -> tuple | None:
    """The whole seconds left to the onset (5..1); nothing when 0. Returns its rectangle."""
    if seconds <= 0:
        return None
    size = countdown_size(canvas)
    x = canvas.width * COUNTDOWN_POS[0]
    y = canvas.height * COUNTDOWN_POS[1]
    canvas.text(str(seconds), (x + 3, y + 3), size, SHADOW)
    return canvas.text(str(seconds), (x, y), size, ACCENT)


def _fmt(v: float) -> str:
    return "-" if not (isinstance(v, float) and math.isfinite(v)) else f"{v:.2f} m"


def draw_score(canvas: Canvas, metrics: dict, title: str = "Run complete") -> None:
    """The subject's feedback after a run (SPEC §8): RMS(e_y) and max|e_y|."""
    w, h = canvas.width, canvas.height
    canvas.fill(BACKDROP)
    big = max(16, int(h * 0.09))
    mid = max(12, int(h * 0.06))
    canvas.text(title, (w / 2, h * 0.22), mid, TEXT)
    canvas.text(
        f"RMS error  {_fmt(metrics.get('rms_ey_m', float('nan')))}", (w / 2, h * 0.45), big, ACCENT
    )
    canvas.text(
        f"max error  {_fmt(metrics.get('max_ey_m', float('nan')))}", (w / 2, h * 0.62), mid, TEXT
    )


def draw_message(canvas: Canvas, message: str, detail: str = "") -> None:
    """A run ended early, or anything the subject and experimenter must read."""
    w, h = canvas.width, canvas.height
    canvas.fill(BACKDROP)
    canvas.text(message, (w / 2, h * 0.42), max(16, int(h * 0.09)), WARN)
    if detail:
        canvas.text(detail, (w / 2, h * 0.6), max(12, int(h * 0.045)), TEXT)


def draw_start(canvas: Canvas, prompt: str = "press the trigger to start") -> None:
    w, h = canvas.width, canvas.height
    canvas.fill(BACKDROP)
    canvas.text("Lateral reposition", (w / 2, h * 0.35), max(16, int(h * 0.08)), TEXT)
    canvas.text(prompt, (w / 2, h * 0.55), max(12, int(h * 0.055)), ACCENT)
