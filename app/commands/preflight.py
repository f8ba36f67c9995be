"""``lrsim preflight``: before a subject arrives, one line per check and exit 0 only when all
pass: the stick is there with its axis, the stick rests at its centre, real-time priority is
granted, the motion bridge answers and is PARKED, the data folder has room for the session,
the display is as large as the window and refreshes at least at the tick rate's half."""

from __future__ import annotations

import argparse
import os
import shutil
from collections.abc import Callable
from pathlib import Path

CHECKS = ("stick", "centre", "priority", "bridge", "disk", "display")


def register(sub: argparse._SubParsersAction) -> None:
    from app.commands.common import add_config_arg

    p = sub.add_parser("preflight", help="check the lab before a session: stick, priority, "
                       "bridge, disk, display (exit 0 only when all pass)")
    p.add_argument("--joystick", type=int, default=None, metavar="N",
                   help="joystick index (default input.joystick)")
    p.add_argument("--axis", type=int, default=None, metavar="N",
                   help="joystick axis (default input.axis)")
    p.add_argument("--data", metavar="DIR", default="data", help="the data folder (./data)")
    p.add_argument("--protocol", metavar="FILE", default=None,
                   help="the session's protocol (its run counts size the disk check)")
    p.add_argument("--rt-priority", type=int, default=10, metavar="N",
                   help="the SCHED_FIFO priority to try (default 10)")
    p.add_argument("--skip", action="append", default=[], choices=CHECKS,
                   help="leave a check out (repeatable), e.g. --skip bridge without a platform")
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=main)


class Check:
    def __init__(self, name: str, ok: bool, detail: str) -> None:
        self.name, self.ok, self.detail = name, ok, detail


def _stick(cfg, args, pg) -> list[Check]:
    idx = cfg.input.joystick if args.joystick is None else args.joystick
    axis = cfg.input.axis if args.axis is None else args.axis
    n = pg.joystick.get_count()
    if not 0 <= idx < n:
        return [Check("stick", False, f"joystick {idx} not found ({n} joystick(s) seen by SDL)"),
                Check("centre", False, "no stick to read")]
    js = pg.joystick.Joystick(idx)
    if not 0 <= axis < js.get_numaxes():
        return [Check("stick", False, f"{js.get_name()!r} has {js.get_numaxes()} axes, "
                      f"axis {axis} asked for"),
                Check("centre", False, "no axis to read")]
    pg.event.pump()
    a = js.get_axis(axis)
    dz = max(cfg.input.dead_zone, 0.05)
    c = cfg.input.axis_centre  # as calibrated (a session measures it at its start)
    return [Check("stick", True, f"joystick {idx} {js.get_name()!r}, axis {axis} of "
                  f"{js.get_numaxes()}"),
            Check("centre", abs(a - c) <= dz, f"axis {axis} rests at {a:+.3f} (within "
                  f"+-{dz:g} of the centre {c:+.3f} when released; a session calibrates "
                  "the stops and the centre at its start)")]


def _priority(args) -> Check:
    if not hasattr(os, "sched_setscheduler"):
        return Check("priority", False, "SCHED_FIFO is not available on this system")
    try:
        old = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
    except (OSError, ValueError) as exc:
        return Check("priority", False, f"SCHED_FIFO {args.rt_priority} refused ({exc}): "
                     "run as root, give CAP_SYS_NICE or an rtprio limit")
    os.sched_setscheduler(0, old[0], old[1])
    return Check("priority", True, f"SCHED_FIFO {args.rt_priority} granted")


def _bridge(cfg) -> Check:
    import json

    import zmq

    ctx = zmq.Context()
    try:
        s = ctx.socket(zmq.REQ)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.RCVTIMEO, 1000)
        s.connect(cfg.bridge.control)
        s.send(b"status")
        try:
            st = json.loads(s.recv())
        except zmq.Again:
            return Check("bridge", False, f"no answer on {cfg.bridge.control} within 1 s "
                         "(is lrsim bridge running?)")
    finally:
        ctx.destroy(linger=0)
    state = st.get("state")
    return Check("bridge", state == "PARKED",
                 f"{cfg.bridge.control} answers: {state}" + ("" if state == "PARKED" else
                                                             f" ({st.get('reason') or ''})"))


def _disk(cfg, args) -> Check:
    from sessions.session import Protocol, load_protocol

    proto = load_protocol(args.protocol, cfg) if args.protocol else Protocol()
    runs = proto.training.max_runs + proto.measurement.runs * len(proto.conditions)
    # float64 per channel per tick, the recorder's framing, and the PNGs and sidecar
    per_run = cfg.timing.ticks() * 17 * 8 * 1.05 + 64_000
    need = 2.0 * runs * per_run  # twice the estimate: exports and reports follow
    where = Path(args.data)
    probe = where if where.exists() else next((p for p in where.parents if p.exists()),
                                               Path("."))
    free = shutil.disk_usage(probe).free
    return Check("disk", free >= need, f"{free / 1e9:.1f} GB free at {probe}, a session of up "
                 f"to {runs} runs needs {need / 1e9:.2f} GB (twice its run files)")


def _display(cfg, pg) -> Check:
    d = cfg.display
    sizes = pg.display.get_desktop_sizes()
    if d.display_index >= len(sizes):
        return Check("display", False, f"display {d.display_index} not found "
                     f"({len(sizes)} display(s))")
    w, h = sizes[d.display_index]
    rates = (pg.display.get_desktop_refresh_rates()
             if hasattr(pg.display, "get_desktop_refresh_rates") else [])
    rate = rates[d.display_index] if d.display_index < len(rates) else 0
    driver = pg.display.get_driver()
    big = d.fullscreen or (w >= d.width and h >= d.height)
    fast = rate >= min(60.0, cfg.timing.rate_hz / 2)
    ok = big and fast and driver not in ("dummy", "offscreen")
    why = "" if driver not in ("dummy", "offscreen") else f"; the {driver} driver shows nothing"
    return Check("display", ok, f"display {d.display_index}: {w}x{h} at {rate} Hz "
                 f"({driver}), window {'fullscreen' if d.fullscreen else f'{d.width}x{d.height}'}"
                 + why)


def main(args: argparse.Namespace) -> int:
    from app.commands.common import check_rt_priority, config_from_args, print_json
    from app.errors import UsageError
    from io_devices.sdl import init_pygame

    check_rt_priority(args.rt_priority)
    for opt in ("joystick", "axis"):
        n = getattr(args, opt)
        if n is not None and not 0 <= n <= 255:
            raise UsageError(f"--{opt} {n}: must be within 0..255 (lrsim devices lists them)")
    cfg = config_from_args(args)
    pg = init_pygame()
    checks: list[Check] = []
    steps: list[tuple[str, Callable[[], list[Check] | Check]]] = [
        ("stick", lambda: _stick(cfg, args, pg)),
        ("priority", lambda: _priority(args)),
        ("bridge", lambda: _bridge(cfg)),
        ("disk", lambda: _disk(cfg, args)),
        ("display", lambda: _display(cfg, pg)),
    ]
    for name, step in steps:
        if name in args.skip and (name != "stick" or "centre" in args.skip):
            continue
        got = step()
        for c in got if isinstance(got, list) else [got]:
            if c.name not in args.skip:
                checks.append(c)
    skipped = [s for s in CHECKS if s in args.skip]
    ok = all(c.ok for c in checks)
    if args.json:
        print_json({"ok": ok, "checks": {c.name: {"ok": c.ok, "detail": c.detail}
                                         for c in checks}, "skipped": skipped})
    else:
        for c in checks:
            print(f"{'ok  ' if c.ok else 'FAIL'}  {c.name:<8} {c.detail}")
        for s in skipped:
            print(f"skip  {s}")
        print("preflight: all checks pass" if ok else
              f"preflight: {sum(not c.ok for c in checks)} check(s) FAILED")
    return 0 if ok else 1

