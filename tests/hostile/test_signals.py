"""Issue 13, finding 4: SIGTERM or SIGHUP during a recording writes the footer, as SIGINT
does (every catchable ending does), in a real process; the footer is read back."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from sessions.runfile import read_run
from tests.hostile.helpers import ROOT

COMMANDS = {
    "headless": ["headless", "--realtime", "--duration", "30"],
    "run": ["run", "--input", "model", "--pilot", "FB", "--duration", "30"],
}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT],
                         ids=lambda s: signal.Signals(s).name)
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_catchable_signal_writes_the_footer(command, sig, tmp_path):
    rec = tmp_path / "r.lrrun"
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
           "PYTHONPATH": str(ROOT)}
    # SIGINT reaches a child as Ctrl-C does only if the child does not inherit SIG_IGN
    proc = subprocess.Popen([sys.executable, "-m", "app", *COMMANDS[command], "--record",
                             str(rec)], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # blocks on disk: the run is flying
            if rec.exists() and rec.stat().st_size > 20_000:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        else:
            pytest.fail("the run never reached the disk")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "Traceback" not in err, err
    data = read_run(rec)
    assert data.footer is not None, data.notes  # the footer, not a torn file
    assert not data.complete and data.n_ticks > 100
    assert data.footer["ticks"] == data.n_ticks
    if sig == signal.SIGINT:
        assert data.footer["reason"] == "interrupted" and proc.returncode == 130
    else:
        name = signal.Signals(sig).name
        assert data.footer["reason"] == f"terminated ({name})"
        assert proc.returncode == 128 + sig
        assert err.strip().splitlines()[-1] == f"lrsim {command}: terminated ({name})"


def test_a_signal_inside_the_raster_kernel_still_shows_the_reason(tmp_path):
    """The signal lands while the horizon's strips are being filled, with the pixel view of
    the window's surface alive in the kernel's frame (the CI failure of stop 18, 1 run in
    ~25 at random instants): the run ends "terminated (SIGTERM)" with its footer, the
    reason's screen is drawn on the unlocked surface, and nothing prints a traceback. The
    signal is sent from inside the kernel's call, the only injected part."""
    rec = tmp_path / "r.lrrun"
    prelude = (
        "import os, signal, sys\n"
        "import scenes.raster as r\n"
        "real = r.fill_strips_impl\n"
        "calls = [0]\n"
        "def fill(px, *a):\n"
        "    calls[0] += 1\n"
        "    if calls[0] == 150:\n"
        "        os.kill(os.getpid(), signal.SIGTERM)  # handled here, px in this frame\n"
        "    return real(px, *a)\n"
        "r.fill_strips_impl = fill\n"
        "from app.cli import main\n"
        "sys.argv = ['lrsim', 'run', '--input', 'model', '--pilot', 'FB', '--duration', '30',"
        f" '--record', {str(rec)!r}]\n"
        "raise SystemExit(main())\n"
    )
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
           "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-c", prelude], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert "Traceback" not in p.stderr, p.stderr
    assert p.returncode == 128 + signal.SIGTERM, p.stderr
    assert p.stderr.strip().splitlines()[-1] == "lrsim run: terminated (SIGTERM)"
    data = read_run(rec)
    assert data.footer is not None and data.footer["reason"] == "terminated (SIGTERM)"
    assert 100 < data.n_ticks < 3000 and data.footer["ticks"] == data.n_ticks


def test_a_signal_inside_the_windows_wait_for_a_frame_still_ends_with_the_reason(tmp_path):
    """The signal lands inside the window thread's Condition.wait for the next frame, just
    after the wait has released its lock (the CI failure of this stop, 1 run in ~6: the
    exception raised there left the lock released under the ``with`` that released it
    again, "cannot release un-acquired lock"). Signals are now remembered where they land
    and raised between frames: the run ends "terminated (SIGTERM)" with its footer, exit
    143 and no traceback. The signal is sent from inside the wait, the only injected part."""
    rec = tmp_path / "r.lrrun"
    prelude = (
        "import os, signal, sys, threading\n"
        "class Cond(threading.Condition):\n"
        "    waits = 0\n"
        "    def __init__(self, *a, **k):\n"
        "        super().__init__(*a, **k)\n"
        "        inner = self._release_save\n"
        "        def release_save():\n"
        "            state = inner()  # the lock is released from here on\n"
        "            if threading.current_thread() is threading.main_thread():\n"
        "                Cond.waits += 1\n"
        "                if Cond.waits == 300:\n"
        "                    os.kill(os.getpid(), signal.SIGTERM)\n"
        "            return state\n"
        "        self._release_save = release_save\n"
        "threading.Condition = Cond\n"
        "from app.cli import main\n"
        "sys.argv = ['lrsim', 'run', '--input', 'model', '--pilot', 'FB', '--duration', '30',"
        f" '--record', {str(rec)!r}]\n"
        "raise SystemExit(main())\n"
    )
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
           "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-c", prelude], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert "Traceback" not in p.stderr, p.stderr
    assert p.returncode == 128 + signal.SIGTERM, p.stderr
    assert p.stderr.strip().splitlines()[-1] == "lrsim run: terminated (SIGTERM)"
    data = read_run(rec)
    assert data.footer is not None and data.footer["reason"] == "terminated (SIGTERM)"
    assert 0 < data.n_ticks < 3000 and data.footer["ticks"] == data.n_ticks
