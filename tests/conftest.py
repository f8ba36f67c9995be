"""Shared test setup: headless SDL everywhere, the packaged default configuration, and the
check of a learning-curve PNG against what it must show."""

from __future__ import annotations

import math
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from app.config import Config, load_config  # noqa: E402


@pytest.fixture(scope="session")
def cfg() -> Config:
    return load_config()


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels(cfg: Config) -> None:
    """Compile (or load) the numba kernels once before any test, so that subprocesses under
    test (a simulator streaming to a bridge, say) never stall for seconds compiling them on a
    machine whose cache is cold."""
    from app.clock import SimClock
    from app.loop import run
    from pilot_models.batch import simulate
    from pilot_models.model_pilot import ModelPilot
    from plant.task import disturbance, target
    from scenes.raster import draw_segments, fill_strips

    simulate(cfg, "RLFF", remnant=True, duration_s=1.0)
    run(cfg, SimClock(), ModelPilot(cfg), [], duration_s=1.0)
    target(0.0, cfg)
    disturbance(0.0, cfg)
    px = np.zeros((4, 4), dtype=np.uint32)  # the scenes' compiled fills
    fill_strips(px, 4, (1.0, 1.0), (0.0, -1.0), np.zeros(1), np.arange(2, dtype=np.uint32))
    draw_segments(px, 4, np.zeros((1, 2)), np.ones((1, 2)), 1)


#: Colours of the learning curve's markers (matplotlib's C0 and C3), and how near (px) a
#: marker's pixels lie to the point it marks (6 pt markers at 100 dpi: radius about 5 px).
C0_RGB = (31, 119, 180)
C3_RGB = (214, 39, 40)
MARKER_PX = 7
ABORTED = "aborted / excluded"


def _check_learning_curve(png, folder, title: str, expect: dict) -> None:
    """The learning-curve PNG at ``png`` shows ``expect``: {series label: [(run, RMS,
    max), ...]} with labels "training", "measurement" and "aborted / excluded", taken by the
    caller from the session's own record (sidecar, run files).

    Three checks, each failing on a wrong or empty plot: (1) the figure the session code
    builds from ``folder`` plots exactly those runs and values in both panels; (2) the PNG
    on disk is 700 x 550 and, pixel for pixel, that figure saved again (so it was written
    from the files as they are now, with this title); (3) in the PNG itself, a marker of
    the series' colour lies at each expected (run, value) through the axes' transform (none
    hidden, e.g. under the legend), and inside the axes every C0 pixel belongs to an
    expected marker."""
    import io

    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    from sessions.summary import CURVE_DPI, learning_curve_figure, session_rows

    rows, _ = session_rows(folder)
    fig = learning_curve_figure(rows, title)
    try:
        axes = fig.axes
        assert len(axes) == 2 and axes[0].get_title() == title
        good = sorted(p for s in ("training", "measurement") for p in expect.get(s, []))
        for i, ax in enumerate(axes):
            lines = {ln.get_label(): ln for ln in ax.get_lines()}
            unlabelled = [ln for k, ln in lines.items() if k.startswith("_")]
            assert len(unlabelled) == 1  # the grey line through the counted runs
            assert list(unlabelled[0].get_xdata()) == [p[0] for p in good]
            shown = {k for k, ln in lines.items() if not k.startswith("_") and len(ln.get_xdata())}
            assert shown == {k for k, v in expect.items() if v}
            for label, pts in expect.items():
                if not pts:
                    continue
                ln = lines[label]
                assert list(ln.get_xdata()) == [p[0] for p in pts], (label, i)
                assert list(ln.get_ydata()) == pytest.approx(
                    [p[1 + i] for p in pts], rel=1e-12, nan_ok=True), (label, i)
        buf = io.BytesIO()
        fig.savefig(buf, dpi=CURVE_DPI)
        buf.seek(0)
        again = mpimg.imread(buf)
        img = mpimg.imread(png)
        assert img.shape == (550, 700, 4)
        np.testing.assert_array_equal(img, again)
        rgb = (img[..., :3] * 255).round().astype(int)
        h = rgb.shape[0]
        for i, ax in enumerate(axes):
            blue = []
            for label, pts in expect.items():
                color = C3_RGB if label == ABORTED else C0_RGB
                for p in pts:
                    if not math.isfinite(p[1 + i]):
                        continue
                    x, y = ax.transData.transform((p[0], p[1 + i]))
                    c, r = int(round(x)), int(round(h - y))
                    near = rgb[r - MARKER_PX:r + MARKER_PX + 1, c - MARKER_PX:c + MARKER_PX + 1]
                    assert (np.abs(near - color).max(-1) <= 20).any(), (label, p, i)
                    if color == C0_RGB:
                        blue.append((c, r))
            x0, y0, x1, y1 = ax.get_window_extent().extents
            rr, cc = np.nonzero(np.abs(rgb - C0_RGB).max(-1) <= 20)
            inside = (cc > x0) & (cc < x1) & (rr > h - y1) & (rr < h - y0)
            assert inside.any() == bool(blue)
            for r, c in zip(rr[inside], cc[inside]):
                assert any(abs(r - br) <= MARKER_PX and abs(c - bc) <= MARKER_PX
                           for bc, br in blue), (i, r, c)
    finally:
        plt.close(fig)


@pytest.fixture(scope="session")
def check_learning_curve():
    """``check(png, folder, title, expect)``: see ``_check_learning_curve``."""
    return _check_learning_curve


@pytest.fixture(scope="session")
def xvfb():
    """An Xvfb on a free display number for the real-window tests: the environment for a
    child process that opens its window there (DISPLAY, SDL_VIDEODRIVER=x11). Skipped, with
    the reason, only where Xvfb cannot start."""
    from xvfb import start_xvfb

    proc, display = start_xvfb()
    if proc is None:
        pytest.skip(display)
    try:
        yield {"DISPLAY": display, "SDL_VIDEODRIVER": "x11"}
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except Exception:  # noqa: BLE001 - a stuck server is killed
            proc.kill()
