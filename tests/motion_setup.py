"""Set-up shared by the tests that run a real motion bridge (tests/io_devices, tests/sessions):
free loopback ports, the bridge configuration they run it with, and the bridge as a real
``lrsim bridge`` process. Importable from every test
folder because pytest puts this folder (the one with the root conftest.py) on sys.path."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import zmq

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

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


class Bridge:
    """A ``lrsim bridge`` subprocess with its log, endpoint and control socket."""

    def __init__(self, tmp: Path, *extra: str, yaml: str = BRIDGE_YAML) -> None:
        self.port, self.cport = free_port(), free_port()
        self.endpoint = f"tcp://127.0.0.1:{self.port}"
        self.control = f"tcp://127.0.0.1:{self.cport}"
        self.log = tmp / f"bridge-{self.port}.jsonl"
        self.cfg_path = tmp / f"bridge-{self.port}.yaml"
        self.cfg_path.write_text(yaml)
        self.stderr_path = tmp / f"bridge-{self.port}.err"
        self._err = open(self.stderr_path, "w")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [PY, "-m", "app", "bridge", "--endpoint", self.endpoint, "--control",
             self.control, "--log", str(self.log), "--config", str(self.cfg_path), *extra],
            cwd=ROOT, env=ENV, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=self._err,
        )
        self.ctx = zmq.Context()
        try:
            self.status(timeout=15.0)
        except BaseException:
            self.close()  # never leave a bridge running behind a failed start
            raise

    def request(self, cmd: str, timeout: float = 2.0) -> dict:
        req = self.ctx.socket(zmq.REQ)
        req.setsockopt(zmq.LINGER, 0)
        req.connect(self.control)
        try:
            req.send_string(cmd)
            if not req.poll(int(timeout * 1000)):
                raise TimeoutError(cmd)
            return json.loads(req.recv())
        finally:
            req.close()

    def status(self, timeout: float = 2.0) -> dict:
        deadline = time.monotonic() + timeout
        while True:
            assert self.proc.poll() is None, self.stderr()
            try:
                return self.request("status", 0.5)
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise

    def wait_state(self, state: str, timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            st = self.status()
            if st["state"] == state:
                return st
            time.sleep(0.05)
        raise AssertionError(f"no {state} within {timeout} s: {self.status()}")

    def terminate(self, timeout: float = 20.0) -> int:
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout)

    def stderr(self) -> str:
        if not self._err.closed:
            self._err.flush()
        return self.stderr_path.read_text()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
        self._err.close()
        self.ctx.destroy(linger=0)

    def read_log(self) -> tuple[dict, list[dict], dict | None]:
        lines = [json.loads(x) for x in self.log.read_text().splitlines() if x.strip()]
        head, rest = lines[0], lines[1:]
        foot = rest.pop() if rest and rest[-1]["kind"] == "footer" else None
        assert head["kind"] == "header" and all(r["kind"] == "tick" for r in rest)
        return head, rest, foot
