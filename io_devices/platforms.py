"""Platform back-ends of the bridge behind one small interface: ``command`` the limited pose
once per bridge tick, ``feedback`` the measured pose (or None), ``close``.

- ``sim``: a simulated platform, a second-order servo per axis (natural frequency, damping),
  whose measured pose the outer monitor checks (following error, position).
- ``udp``: the limited pose as one little-endian datagram per tick to a controller's
  host:port, the way most motion controllers take commands (layout below, docs/MOTION.md).
- ``null``: takes commands, does nothing (dry runs of the bridge).
"""

from __future__ import annotations

import socket
import struct
from collections.abc import Callable
from typing import Any, Protocol

from io_devices.bridge_core import STATE_CODE, TickOut
from plant.registry import Registry

#: UDP datagram, little-endian, 72 bytes:
#: magic b"LRSB", version u16 (1), state u16 (0 PARKED 1 ENGAGING 2 TRACKING 3 FADING 4 FAULT),
#: tick u64 (bridge tick counter), stamp_ns i64 (CLOCK_MONOTONIC at send),
#: roll rad, roll_rate rad/s, roll_acc rad/s^2, lateral m, lateral_vel m/s, lateral_acc m/s^2
#: (float64 each).
DATAGRAM = struct.Struct("<4sHHQq6d")
MAGIC = b"LRSB"
DATAGRAM_VERSION = 1


def pack_datagram(tick: int, stamp_ns: int, out: TickOut) -> bytes:
    return DATAGRAM.pack(
        MAGIC,
        DATAGRAM_VERSION,
        STATE_CODE[out.state],
        tick,
        stamp_ns,
        out.roll,
        out.roll_rate,
        out.roll_acc,
        out.lateral,
        out.lateral_vel,
        out.lateral_acc,
    )


def unpack_datagram(data: bytes) -> dict:
    """The fields of one datagram (for controllers written in Python, and the tests)."""
    magic, ver, state, tick, stamp, *vals = DATAGRAM.unpack(data)
    if magic != MAGIC or ver != DATAGRAM_VERSION:
        raise ValueError("not an lrsim bridge datagram")
    names = ("roll", "roll_rate", "roll_acc", "lateral", "lateral_vel", "lateral_acc")
    return {"state": state, "tick": tick, "stamp_ns": stamp, **dict(zip(names, vals))}


class Platform(Protocol):
    name: str

    def command(self, tick: int, stamp_ns: int, out: TickOut) -> None: ...

    def feedback(self) -> dict[str, float] | None: ...

    def stats(self) -> dict: ...

    def close(self) -> None: ...


class NullPlatform:
    name = "null"

    def command(self, tick: int, stamp_ns: int, out: TickOut) -> None:
        pass

    def feedback(self) -> dict[str, float] | None:
        return None

    def stats(self) -> dict:
        return {}

    def close(self) -> None:
        pass


class SimPlatform:
    """A second-order servo per axis: x'' = w^2 (x_cmd - x) - 2 zeta w x', integrated with
    ``substeps`` semi-implicit Euler steps per bridge tick (stable for w dt/substeps << 1)."""

    name = "sim"

    def __init__(self, dt: float, omega: float = 40.0, zeta: float = 0.9, substeps: int = 8):
        self.h = dt / substeps
        self.n = substeps
        self.w2 = omega * omega
        self.c = 2.0 * zeta * omega
        self.x = {"roll": 0.0, "lateral": 0.0}
        self.xd = {"roll": 0.0, "lateral": 0.0}

    def command(self, tick: int, stamp_ns: int, out: TickOut) -> None:
        h, w2, c = self.h, self.w2, self.c
        for name, cmd in (("roll", out.roll), ("lateral", out.lateral)):
            x, xd = self.x[name], self.xd[name]
            for _ in range(self.n):
                xd += h * (w2 * (cmd - x) - c * xd)
                x += h * xd
            self.x[name], self.xd[name] = x, xd

    def feedback(self) -> dict[str, float] | None:
        return dict(self.x)

    def stats(self) -> dict:
        return {}

    def close(self) -> None:
        pass


class UdpPlatform:
    """One datagram per tick to host:port; a full socket buffer or an unreachable port is
    counted, never raised into the bridge loop."""

    name = "udp"

    def __init__(self, host: str, port: int) -> None:
        self.addr = (host, port)
        fam = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.sock = socket.socket(fam, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sent = 0
        self.errors = 0

    def command(self, tick: int, stamp_ns: int, out: TickOut) -> None:
        try:
            self.sock.sendto(pack_datagram(tick, stamp_ns, out), self.addr)
            self.sent += 1
        except OSError:
            self.errors += 1

    def feedback(self) -> dict[str, float] | None:
        return None

    def stats(self) -> dict:
        return {"udp_sent": self.sent, "udp_errors": self.errors}

    def close(self) -> None:
        self.sock.close()


#: The platform back-ends (``bridge.platform``, ``lrsim bridge --platform``): name ->
#: factory(bridge config, dt). A new back-end is one class plus one line here.
PLATFORMS: Registry[Callable[[Any, float], Platform]] = Registry("platform")
PLATFORMS.register("sim", lambda b, dt: SimPlatform(dt, b.sim_omega, b.sim_zeta))
PLATFORMS.register("udp", lambda b, dt: UdpPlatform(b.udp_host, b.udp_port))
PLATFORMS.register("null", lambda b, dt: NullPlatform())


def make_platform(b, dt: float) -> Platform:
    """The back-end named by ``cfg.bridge.platform``."""
    return PLATFORMS.get(b.platform)(b, dt)
