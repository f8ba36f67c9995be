"""Set-up shared by the tests that run a real motion bridge (tests/io_devices, tests/sessions):
free loopback ports and the bridge configuration they run it with. Importable from every test
folder because pytest puts this folder (the one with the root conftest.py) on sys.path."""

from __future__ import annotations

import socket

# Faster lateral limits than the defaults keep the tests short (engaging from neutral to the
# run's start at -3.66 m takes ~2 s instead of ~5 s); the tests read the limits from the log.
# A longer stale gap and age limit than the defaults (100 ms, 50 ms, tested exactly with the
# simulated clock in test_bridge_core.py) keep a loaded CI machine's scheduling hiccups from
# fading a stream the test means to keep.
BRIDGE_YAML = """\
bridge:
  stale_ms: 300.0
  max_age_ms: 250.0
  engage_velocity_fraction: 1.0
  lateral: {position: 4.5, velocity: 3.0, acceleration: 4.0}
  monitor:
    lateral: {position: 4.65, velocity: 3.5, acceleration: 5.0, following_error: 0.3}
"""


def free_port() -> int:
    """A loopback TCP port nobody holds right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
