"""An X server for the tests of the real window path: Xvfb on a free display number."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path


def start_xvfb(width: int = 1920, height: int = 1080, tries: int = 20):
    """(process, ":N") of an Xvfb that answers, or (None, reason) where none can start."""
    exe = shutil.which("Xvfb")
    if exe is None:
        return None, "Xvfb is not installed (.ci/run installs it: apt-get install xvfb)"
    last = ""
    for n in range(90 + os.getpid() % 50, 90 + os.getpid() % 50 + tries):
        if Path(f"/tmp/.X{n}-lock").exists() or Path(f"/tmp/.X11-unix/X{n}").exists():
            continue
        err = tempfile.TemporaryFile()
        p = subprocess.Popen([exe, f":{n}", "-screen", "0", f"{width}x{height}x24",
                              "-nolisten", "tcp"], stdout=subprocess.DEVNULL, stderr=err)
        for _ in range(100):  # up to 5 s for its socket
            if p.poll() is not None:
                break
            if Path(f"/tmp/.X11-unix/X{n}").exists():
                return p, f":{n}"
            time.sleep(0.05)
        if p.poll() is None:
            p.kill()
        p.wait()
        err.seek(0)
        last = err.read().decode(errors="replace").strip().splitlines()[-1:]
    return None, f"Xvfb did not start on {tries} display numbers ({' '.join(last)})"
