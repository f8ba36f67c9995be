"""Measure the start pose's stream between the runs of a session-like sequence (issue 11):
a real ``lrsim bridge --platform sim --log`` process, one persistent motion stream (a Rig) and
``--runs`` short real-time model runs through ``app.runs.fly``; between the runs the main
thread holds the interpreter lock for ``--hold-s`` seconds (a backtracking regex: one C call
that never lets go of the lock), optionally beside ``--hogs`` CPU-bound processes started and
stopped here (each ends itself after 300 s). Prints the bridge's states and the stream's
longest silences (``io_devices.bridge_log.stream_silences``) as JSON.

    PYTHONPATH=. .venv/bin/python scripts/ready_gaps.py --runs 3 --hold-s 1.0 --hogs 8

Runs against any tree with ``app.runs.Rig`` and ``fly`` (PYTHONPATH=<tree>): old and new.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def hold_lock(seconds: float) -> float:
    """Hold the interpreter lock for about ``seconds`` in one C call (a backtracking regex:
    2^n steps, never letting go of the lock); the time it took."""
    import math

    pat = re.compile(r"(a+)+$")
    t0 = time.perf_counter()
    pat.match("a" * 16 + "b")
    one = max(time.perf_counter() - t0, 1e-6)  # 2^16 steps
    n = 16 + max(0, round(math.log2(seconds / one)))
    t0 = time.perf_counter()
    pat.match("a" * n + "b")
    return time.perf_counter() - t0


def _silences():
    """``stream_silences`` of this tree (the tree measured may be an older one)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_bl", ROOT / "io_devices" / "bridge_log.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.read_log, mod.stream_silences


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--hold-s", type=float, default=1.0)
    ap.add_argument("--hogs", type=int, default=0)
    ap.add_argument("--stale-ms", type=float, default=100.0)
    args = ap.parse_args()

    from motion_setup import Bridge

    from app.config import load_config
    from app.runs import Rig, RunSpec, fly
    read_log, stream_silences = _silences()

    # each hog ends itself after 300 s (SIGALRM) if this process cannot stop it
    hogs = [subprocess.Popen([sys.executable, "-c",
                              "import signal\nsignal.alarm(300)\nwhile 1: pass"])
            for _ in range(args.hogs)]
    tmp = Path(tempfile.mkdtemp(prefix="ready-gaps-"))
    yaml = (f"bridge:\n  stale_ms: {args.stale_ms}\n  max_age_ms: 250.0\n"
            "  engage_velocity_fraction: 1.0\n"
            "  lateral: {position: 4.5, velocity: 3.0, acceleration: 4.0}\n"
            "  monitor:\n    lateral: {position: 4.65, velocity: 3.5, acceleration: 5.0, "
            "following_error: 0.3}\n")
    bridge = Bridge(tmp, "--platform", "sim", yaml=yaml)
    held = []
    try:
        lab = tmp / "lab.yaml"
        lab.write_text(f"bridge: {{control: '{bridge.control}'}}\n")
        cfg = load_config(str(lab))
        load = Path("/proc/loadavg").read_text().split()[0]
        with Rig.open(cfg, window=False, motion=bridge.endpoint) as rig:
            for i in range(args.runs):
                out = fly(RunSpec(cfg, input="model", seed=i, realtime=True,
                                  duration_s=args.duration, motion=bridge.endpoint), rig)
                assert out.complete, out.reason
                if i < args.runs - 1 and args.hold_s > 0:
                    held.append(round(hold_lock(args.hold_s), 3))
        time.sleep(0.3)
        bridge.terminate()
    finally:
        bridge.close()
        for h in hogs:
            h.kill()
            h.wait()
    lines = read_log(bridge.log)
    events = [(r["clock"], r["event"]) for r in lines if r.get("event")]
    foot = lines[-1]
    print(json.dumps({"load_at_start": load, "hogs": args.hogs, "lock_held_s": held,
                      "events": events, "rejected": foot.get("rejected"),
                      "reasons": foot.get("reasons"), "lost": foot.get("lost"),
                      "silences": stream_silences(lines, state=None), "log": str(bridge.log)},
                     indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
