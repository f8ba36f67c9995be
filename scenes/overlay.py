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


# ----------------------------------------------------------------------------- session screens
#: The experimenter's keys, shown small at the bottom of every session screen.
OPERATOR_KEYS = "P pause   R repeat last run   Q end session"
HINT = (150, 165, 185)


def _hint(canvas: Canvas, text: str) -> None:
    canvas.text(text, (canvas.width / 2, canvas.height * 0.92), max(10, int(canvas.height * 0.035)),
                HINT)


def draw_trigger(canvas: Canvas, run: int, kind: str, detail: str = "",
                 keys: str = OPERATOR_KEYS, platform: str = "") -> None:
    """Before each run of a session: the subject starts it with the trigger (or space).
    ``platform``: the motion platform's state for the experimenter (a small line above the
    keys, e.g. "platform TRACKING" or "no motion"); never a timing verdict."""
    w, h = canvas.width, canvas.height
    canvas.fill(BACKDROP)
    canvas.text(f"Run {run} ({kind})", (w / 2, h * 0.33), max(16, int(h * 0.08)), TEXT)
    canvas.text(f"press the trigger / space to start run {run}", (w / 2, h * 0.52),
                max(12, int(h * 0.055)), ACCENT)
    if detail:
        canvas.text(detail, (w / 2, h * 0.66), max(10, int(h * 0.04)), TEXT)
    if platform:
        canvas.text(platform, (w / 2, h * 0.86), max(9, int(h * 0.032)), TEXT)
    _hint(canvas, keys)


def draw_calibration(canvas: Canvas, reading: float, lo: float, hi: float,
                     message: str = "", keys: str = "space: done   Q end session") -> None:
    """The stick's calibration at a session's start: the axis's travel as a bar, the
    reading now (a marker) and the extremes seen so far (ticks); ``message`` says what is
    missing when the experimenter pressed space too early."""
    w, h = canvas.width, canvas.height
    canvas.fill(BACKDROP)
    canvas.text("Stick calibration", (w / 2, h * 0.2), max(16, int(h * 0.08)), TEXT)
    canvas.text("move the stick to its left and right stops, then let it go",
                (w / 2, h * 0.34), max(11, int(h * 0.045)), ACCENT)
    x0, x1, y = w * 0.15, w * 0.85, h * 0.55

    def x(a: float) -> float:
        return x0 + (max(-1.0, min(1.0, a)) + 1.0) / 2.0 * (x1 - x0)

    canvas.line(TEXT, (x0, y), (x1, y), max(1, int(h * 0.006)))
    canvas.line(TEXT, (x(0.0), y - h * 0.03), (x(0.0), y + h * 0.03), 1)
    for a in (lo, hi):
        if abs(a) <= 1.0:
            canvas.line(ACCENT, (x(a), y - h * 0.05), (x(a), y + h * 0.05), 2)
    if abs(reading) <= 1.0:
        canvas.circle(ACCENT, (x(reading), y), max(4, int(h * 0.02)))
    seen = (f"reading {reading:+.3f}   stops seen {lo:+.3f} / {hi:+.3f}" if abs(lo) <= 1.0
            else f"reading {reading:+.3f}")
    canvas.text(seen, (w / 2, h * 0.68), max(10, int(h * 0.04)), TEXT)
    if message:
        canvas.text(message, (w / 2, h * 0.78), max(10, int(h * 0.038)), ACCENT)
    _hint(canvas, keys)


def draw_run_score(canvas: Canvas, run: int, kind: str, metrics: dict, complete: bool,
                   reason: str = "", keys: str = OPERATOR_KEYS) -> None:
    """After each run of a session: the score (SPEC §8), or why the run ended early."""
    if complete:
        draw_score(canvas, metrics, title=f"Run {run} ({kind}) complete")
    else:
        detail = "" if reason == "stopped by operator" else "the run was aborted"
        draw_message(canvas, reason or "the run did not complete", detail)
        canvas.text(f"Run {run} ({kind})", (canvas.width / 2, canvas.height * 0.22),
                    max(12, int(canvas.height * 0.06)), TEXT)
    _hint(canvas, keys)


def draw_paused(canvas: Canvas) -> None:
    w, h = canvas.width, canvas.height
    canvas.fill(BACKDROP)
    canvas.text("Paused", (w / 2, h * 0.42), max(16, int(h * 0.1)), ACCENT)
    canvas.text("P to continue   Q end session", (w / 2, h * 0.6), max(12, int(h * 0.05)), TEXT)


def draw_plateau(canvas: Canvas, lines: list[str]) -> None:
    """The training rule is met (or training hit its limit): the experimenter decides."""
    w, h = canvas.width, canvas.height
    canvas.fill(BACKDROP)
    canvas.text("Training plateau?", (w / 2, h * 0.25), max(16, int(h * 0.08)), TEXT)
    for i, line in enumerate(lines):
        canvas.text(line, (w / 2, h * (0.4 + 0.07 * i)), max(10, int(h * 0.045)), TEXT)
    canvas.text("Y start measurement   N continue training", (w / 2, h * 0.78),
                max(12, int(h * 0.055)), ACCENT)
    _hint(canvas, OPERATOR_KEYS)
