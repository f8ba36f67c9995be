"""``lrsim bridge``: the safety process between the motion stream and the motion platform
(docs/MOTION.md). ``lrsim bridge keys DIR`` makes the CURVE key pairs for ``--curve DIR``."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bridge",
        help="run the motion bridge: stream in, limited platform commands out",
        description="Bind a SUB socket for the simulator's motion stream, validate every "
        "message, and drive the platform within its limits; park it whenever the stream "
        "stops, stalls or goes wrong. SIGINT/SIGTERM fade to neutral, then exit.",
        epilog="exit status: 0 parked after a stop; 1 stopped in FAULT, at neutral; 2 bad "
        "options or config; 3 an internal error, the last-resort fade brought the platform to "
        "neutral; 4 the platform failed, its last command stands (docs/MOTION.md)",
    )
    p.add_argument("--endpoint", metavar="EP", help="SUB endpoint to bind (bridge.endpoint)")
    p.add_argument("--control", metavar="EP", help="REP control endpoint (bridge.control)")
    p.add_argument("--status", metavar="EP",
                   help="PUB status stream to bind, for a simulator on another host "
                        "(bridge.status)")
    from io_devices.platforms import PLATFORMS

    p.add_argument("--platform", choices=PLATFORMS.names(), help="back-end (bridge.platform)")
    p.add_argument("--udp", metavar="HOST:PORT", help="udp back-end target (bridge.udp_*)")
    p.add_argument("--rate", type=float, metavar="HZ", help="bridge loop rate (bridge.rate_hz)")
    p.add_argument("--rt-priority", type=int, metavar="N",
                   help="SCHED_FIFO priority of the loop, 0 = normal (bridge.rt_priority)")
    p.add_argument("--log", metavar="FILE", help="JSON Lines log: a header, then one line a tick")
    p.add_argument("--curve", metavar="DIR", help="CURVE server with the allow-list DIR/allowed/")
    p.add_argument(
        "--insecure",
        action="store_true",
        help="allow a non-loopback endpoint without CURVE (anyone on the network could move "
        "the platform within its limits)",
    )
    p.add_argument("--max-seconds", type=float, metavar="S", help=argparse.SUPPRESS)
    add_config(p)
    ks = p.add_subparsers(dest="bridge_command", metavar="{keys}")
    k = ks.add_parser("keys", help="make CURVE key pairs for --curve DIR")
    k.add_argument("dir", metavar="DIR")
    k.add_argument("--client", default="simulator", help="client key name (default simulator)")
    p.set_defaults(func=main)


def add_config(p: argparse.ArgumentParser) -> None:
    from app.commands.common import add_config_arg

    add_config_arg(p)


def _udp(value: str | None) -> tuple[str | None, int | None]:
    from app.errors import UsageError

    if value is None:
        return None, None
    host, sep, port = value.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise UsageError(f"--udp {value}: expected HOST:PORT with a port 1..65535")
    return host.strip("[]"), int(port)


def main(args: argparse.Namespace) -> int:
    from app.commands.common import config_from_args, print_json
    from app.errors import UsageError

    if getattr(args, "bridge_command", None) == "keys":
        from io_devices.bridge import make_keys

        made = make_keys(args.dir, args.client)
        print(f"server key pair: {made['server_secret']} (keep it on the bridge's host)")
        print(f"client key pair: {made['client_secret']} (set motion.curve_secret_key)")
        print(f"bridge public key: {made['server_public']} (set motion.curve_server_key)")
        print(f"allow-list: {made['allowed']}/ (the bridge accepts only the keys in it)")
        print_json(made)
        return 0
    if args.rate is not None and not 10.0 <= args.rate <= 2000.0:
        raise UsageError(f"--rate {args.rate}: must be within 10..2000 Hz")
    if args.max_seconds is not None and not args.max_seconds > 0:
        raise UsageError(f"--max-seconds {args.max_seconds}: must be > 0")
    host, port = _udp(args.udp)
    cfg = config_from_args(
        args,
        **{
            "bridge.endpoint": args.endpoint,
            "bridge.control": args.control,
            "bridge.status": args.status,
            "bridge.platform": args.platform,
            "bridge.udp_host": host,
            "bridge.udp_port": port,
            "bridge.rate_hz": args.rate,
            "bridge.rt_priority": args.rt_priority,
        },
    )
    from io_devices.bridge import BridgeProcess

    proc = BridgeProcess(
        cfg.bridge,
        curve_dir=args.curve,
        insecure=args.insecure,
        log_path=args.log,
        max_seconds=args.max_seconds,
    )
    return proc.run()
