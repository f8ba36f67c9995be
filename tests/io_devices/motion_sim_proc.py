"""A simulator process for the bridge tests: the real loop, plant, model pilot and
MotionPublisher, paced to wall time (a stand-in for the lab's real-time clock until
``lrsim headless --realtime`` exists).

    python tests/io_devices/motion_sim_proc.py ENDPOINT DURATION_S [CONFIG.yaml] [SEED]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from app.config import load_config  # noqa: E402
from app.loop import run  # noqa: E402
from io_devices.motion import MotionPublisher  # noqa: E402
from pilot_models.model_pilot import ModelPilot  # noqa: E402


class PacedClock:
    """Tick k starts at k*dt of wall time (sleep only; good to a millisecond or so)."""

    realtime = True
    speed = 1.0

    def __init__(self, rate_hz: float) -> None:
        self.dt = 1.0 / rate_hz
        self.t0 = 0.0

    def start(self) -> None:
        self.t0 = time.monotonic()

    def wait(self, k: int) -> float:
        due = self.t0 + k * self.dt
        now = time.monotonic()
        if now < due:
            time.sleep(due - now)
        return time.monotonic() - self.t0

    def stats(self) -> dict:
        return {"clock": "paced"}


def main() -> int:
    endpoint, duration = sys.argv[1], float(sys.argv[2])
    cfg = load_config(sys.argv[3] if len(sys.argv) > 3 and sys.argv[3] else None)
    seed = int(sys.argv[4]) if len(sys.argv) > 4 else 0
    pub = MotionPublisher(endpoint, cfg)
    out = run(cfg, PacedClock(cfg.timing.rate_hz), ModelPilot(cfg), [pub], seed=seed,
              duration_s=duration)
    print(f"sent={pub.sent} dropped={pub.dropped} connected={pub.connected} "
          f"ticks={out.ticks}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
