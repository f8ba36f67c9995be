"""The real bridge process (``lrsim bridge``) over loopback TCP with real simulator processes:
tracking, a stream that stops, a simulator restart, SIGTERM, junk, the UDP back-end and CURVE.
All traffic stays on 127.0.0.1; every subprocess is killed in ``finally``."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import pytest
import zmq
import zmq.auth
from motion_setup import BRIDGE_YAML, Bridge, free_port

from app.cli import main as cli_main
from app.config import load_config
from io_devices.bridge_core import BridgeCore
from io_devices.motion_protocol import encode
from io_devices.platforms import DATAGRAM, SimPlatform, unpack_datagram
from pilot_models.batch import simulate
from plant import channels as ch

ROOT = Path(__file__).resolve().parents[2]
SIM = Path(__file__).with_name("motion_sim_proc.py")
PY = sys.executable
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

def sim(endpoint: str, duration: float, cfg_path: Path | None = None, seed: int = 0):
    return subprocess.Popen(
        [PY, str(SIM), endpoint, str(duration), str(cfg_path or ""), str(seed)],
        cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )


def kill(*procs) -> None:
    for p in procs:
        if p is not None and p.poll() is None:
            p.kill()
            p.wait(5)


def runs_of(states: list[str]) -> list[str]:
    out: list[str] = []
    for s in states:
        if not out or out[-1] != s:
            out.append(s)
    return out


def assert_within_limits(head: dict, ticks: list[dict]) -> None:
    """Numerically from the log: every step's position, velocity, acceleration and jerk
    (|d acc| / dt) within the header's limits; the logged rates are the pose's exact
    derivatives (continuity)."""
    dt = 1.0 / head["rate_hz"]
    assert [r["k"] for r in ticks] == list(range(len(ticks)))  # one line per tick, none lost
    for axis, vel, acc in (("roll", "roll_rate", "roll_acc"),
                           ("lateral", "lateral_vel", "lateral_acc")):
        lim = head["limits"][axis]
        p = [r[axis] for r in ticks]
        v = [r[vel] for r in ticks]
        a = [r[acc] for r in ticks]
        assert max(abs(x) for x in p) <= lim["position"] + 1e-12
        assert max(abs(x) for x in a) <= lim["acceleration"]
        for i in range(1, len(p)):
            assert abs(p[i] - p[i - 1]) / dt <= lim["velocity"] * (1 + 1e-9) + 1e-12
            assert abs(v[i] - v[i - 1]) / dt <= lim["acceleration"] * (1 + 1e-9) + 1e-9
            assert abs(a[i] - a[i - 1]) / dt <= lim["jerk"] * (1 + 1e-9) + 1e-9, (
                axis, ticks[i]["state"], i)
            assert p[i] - p[i - 1] == pytest.approx(0.5 * (v[i] + v[i - 1]) * dt, abs=1e-12)
        for i in range(2, len(p)):
            acc = (p[i] - 2 * p[i - 1] + p[i - 2]) / (dt * dt)
            assert abs(acc) <= lim["acceleration"] * (1 + 1e-6) + 1e-6


def test_stream_tracks_stops_restarts_and_sigterm_fades(tmp_path: Path) -> None:
    """Simulator 1 engages and is tracked, then dies (no "end"): stale -> FADING -> PARKED.
    Simulator 2 (a restart, seq from 0 again) is a new stream and engages after the fade.
    SIGTERM fades to neutral, then the bridge exits 0."""
    b = Bridge(tmp_path, "--platform", "sim")
    s1 = s2 = None
    try:
        s1 = sim(b.endpoint, 30.0, seed=0)
        b.wait_state("TRACKING", 20.0)
        time.sleep(1.5)
        s1.kill()
        s1.wait(5)
        b.wait_state("PARKED", 10.0)
        s2 = sim(b.endpoint, 30.0, seed=1)
        b.wait_state("TRACKING", 20.0)
        time.sleep(0.5)
        assert b.terminate() == 0
    finally:
        kill(s1, s2)
        b.close()
    head, ticks, foot = b.read_log()
    cfg = load_config(b.cfg_path)
    assert head["limits"]["roll"] == {"position": 0.6, "velocity": 1.0, "acceleration": 4.0,
                                      "jerk": 40.0}
    assert head["limits"]["lateral"]["position"] == 4.5
    states = [r["state"] for r in ticks]
    assert runs_of(states) == [
        "PARKED", "ENGAGING", "TRACKING", "FADING", "PARKED", "ENGAGING", "TRACKING", "FADING",
        "PARKED",
    ]
    events = [r["event"] for r in ticks if "event" in r]
    assert events[2].endswith("TRACKING->FADING: stale stream")
    assert events[6].endswith("TRACKING->FADING: stop requested")
    assert foot["streams"] == 2 and foot["rejected"] == 0 and foot["state"] == "PARKED"
    assert ticks[-1]["roll"] == pytest.approx(0.0, abs=1e-3)
    assert ticks[-1]["lateral"] == pytest.approx(0.0, abs=1e-3)
    assert_within_limits(head, ticks)
    # the stream is SPEC §10's cue of the very run the batch kernel computes
    i_fade = states.index("FADING")
    first = [r for r in ticks[:i_fade] if r["state"] == "TRACKING"]
    assert len(first) > 200
    fr = simulate(cfg, seed=0, duration_s=30.0)
    for r in first:
        k = round(r["msg_t"] / 0.01)
        assert r["msg_roll"] == pytest.approx(0.5 * fr[k, ch.PHI], abs=1e-12)
        assert r["msg_lateral"] == pytest.approx(0.06 * (fr[k, ch.Y] - 60.96), abs=1e-12)
        assert abs(r["platform_roll"] - r["roll"]) < 0.05  # the sim servo follows
    # the limited pose follows the command closely while the stream lives (not in the
    # stale_ms after the kill, when the last command is held and the axis comes to rest)
    live = [r for r in first if r["seq"] < first[-1]["seq"]]
    assert len(live) > 200
    for r in live:
        assert abs(r["roll"] - r["msg_roll"]) < 0.02
        assert abs(r["lateral"] - r["msg_lateral"]) < 0.02
    assert min(r["lateral"] for r in first) < -3.6  # the run starts at 0.06 (0 - D/2)
    err = b.stderr()
    assert "TRACKING->FADING: stale stream" in err and "stop requested" in err


def _valid(seq: int, roll: float = 0.1, lateral: float = 0.5, mode: str = "run") -> bytes:
    return encode({"v": 1, "seq": seq, "t": (seq % 10**5) * 0.01, "stamp_ns": time.monotonic_ns(),
                   "roll": roll, "lateral": lateral, "roll_rate": 0.0, "lateral_vel": 0.0,
                   "lateral_acc": 0.0, "mode": mode})


def _junk(i: int) -> bytes:
    kinds = [
        b"\xde\xad\xbe\xef garbage",
        _valid(10**9)[:-3],  # truncated
        msgpack.packb({"v": 1, "seq": 5, "roll": float("nan")}),
        encode({**msgpack.unpackb(_valid(10**12)), "roll": float("nan")}),
        encode({**msgpack.unpackb(_valid(10**12 + 1)), "lateral": "4.0"}),
        encode({**msgpack.unpackb(_valid(10**12 + 2)), "roll": 50.0}),  # beyond the envelope
        encode({**msgpack.unpackb(_valid(10**12 + 3)), "stamp_ns": 1}),  # ancient
        _valid(1),  # an old seq inside the live stream
    ]
    return kinds[i % len(kinds)]


def test_junk_never_moves_the_platform_and_udp_carries_the_pose(tmp_path: Path) -> None:
    uport = free_port()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
    rx.bind(("127.0.0.1", uport))
    rx.setblocking(False)
    ctx = zmq.Context()
    b = Bridge(tmp_path, "--platform", "udp", "--udp", f"127.0.0.1:{uport}")
    marks: dict[str, int] = {}
    hl = None
    try:
        # a fast headless run with --motion (not paced: most messages are dropped, the rest
        # engage briefly and fade on "end")
        lab = tmp_path / "lab.yaml"
        lab.write_text(f"bridge: {{control: '{b.control}'}}\n")
        hl = subprocess.run(
            [PY, "-m", "app", "headless", "--duration", "0.5", "--motion", b.endpoint,
             "--config", str(lab)],
            cwd=ROOT, env=ENV, capture_output=True, timeout=60,
        )
        assert hl.returncode == 0, hl.stderr
        b.wait_state("PARKED", 20.0)
        good = ctx.socket(zmq.PUB)
        bad = ctx.socket(zmq.PUB)
        for sock in (good, bad):
            sock.setsockopt(zmq.LINGER, 0)
            sock.connect(b.endpoint)
        time.sleep(0.3)
        st = b.status()
        marks["parked_junk"] = st["tick"]
        rej0 = st["rejected"]
        seq = 100
        # 1. parked: junk mixed into valid run messages, never ten valid in a row
        for i in range(60):
            if i % 4 == 3:
                bad.send(_junk(i))
            else:
                good.send(_valid(seq))
                seq += 1
            time.sleep(0.01)
        bad.send(b"\x00" * 100_000)  # huge: libzmq drops the connection (MAXMSGSIZE)
        time.sleep(0.2)
        st = b.status()
        assert st["state"] == "PARKED" and st["rejected"] > rej0 + 10
        marks["valid_stream"] = st["tick"]
        # 2. a valid stream engages; sparse junk is rejected while tracking continues
        t_end = time.monotonic() + 8.0
        while time.monotonic() < t_end and b.status()["state"] != "TRACKING":
            for _ in range(5):
                good.send(_valid(seq))
                seq += 1
                time.sleep(0.01)
        assert b.status()["state"] == "TRACKING"
        for i in range(100):
            good.send(_valid(seq))
            seq += 1
            if i % 20 == 10:
                bad.send(_junk(i // 20 + 2))
            time.sleep(0.01)
        st = b.status()
        assert st["state"] == "TRACKING"
        marks["burst"] = st["tick"]
        # 3. a burst of junk: repeated invalid input fades while valid messages keep coming
        for i in range(40):
            good.send(_valid(seq))
            seq += 1
            bad.send(_junk(i))
            time.sleep(0.005)
        assert b.wait_state("FADING", 2.0)
        for _ in range(100):
            good.send(_valid(seq))
            seq += 1
            time.sleep(0.01)
        assert b.terminate() == 0
    finally:
        kill(b.proc)
        b.close()
        ctx.destroy(linger=0)
        datagrams = []
        try:
            while True:
                datagrams.append(rx.recv(1024))
        except BlockingIOError:
            pass
        rx.close()
    head, ticks, foot = b.read_log()
    assert_within_limits(head, ticks)
    # parked through all the junk of phase 1 (the run before engaged to its start pose,
    # -3.66 m, and faded back: PARKED is declared within the parked tolerance and the pose
    # then settles on neutral): the junk never moved it away, not by a bit
    phase1 = ticks[marks["parked_junk"]:marks["valid_stream"]]
    assert phase1 and all(r["state"] == "PARKED" for r in phase1)
    for axis in ("roll", "lateral"):
        mags = [abs(r[axis]) for r in phase1]
        # (settling, the pose may cross neutral by a rounding error: 1e-12 m or rad)
        assert mags[0] <= 0.0005 and all(b <= a + 1e-12 for a, b in zip(mags, mags[1:])), axis
    # from the valid stream on, the pose only ever lies between neutral and its command
    later = ticks[marks["valid_stream"]:]
    assert all(-1e-9 <= r["roll"] <= 0.1 + 1e-9 for r in later)
    assert all(-1e-9 <= r["lateral"] <= 0.5 + 1e-9 for r in later)
    tracking = [r for r in ticks[marks["valid_stream"]:marks["burst"]] if r["state"] == "TRACKING"]
    assert tracking and all(abs(r["roll"] - 0.1) < 1e-3 for r in tracking[20:])
    assert any("repeated invalid input" in r.get("event", "") for r in ticks)
    reasons = foot["reasons"]
    for reason in ("msgpack", "keys", "not_finite", "type", "envelope", "stale", "seq"):
        assert reasons.get(reason, 0) > 0, reasons
    assert foot["disconnects"] >= 1  # the huge message cost its sender the connection
    per_tick: dict[str, int] = {}
    for r in ticks:
        for reason, n in r.get("rejects", {}).items():
            per_tick[reason] = per_tick.get(reason, 0) + n
    assert per_tick == reasons  # every rejection is logged on the tick it arrived
    assert "rejected (not_finite" in b.stderr()
    # the UDP back-end sent every tick's limited pose in the documented datagram
    assert all(len(d) == DATAGRAM.size for d in datagrams)
    dg = {x["tick"]: x for x in map(unpack_datagram, datagrams)}
    assert len(dg) >= 0.95 * len(ticks)
    for r in ticks[:: 7]:
        if r["k"] in dg:
            assert dg[r["k"]]["roll"] == r["roll"] and dg[r["k"]]["lateral"] == r["lateral"]
            assert dg[r["k"]]["lateral_vel"] == r["lateral_vel"]


def test_curve_only_allowed_simulators_move_the_platform(tmp_path: Path) -> None:
    keys = tmp_path / "keys"
    made = subprocess.run([PY, "-m", "app", "bridge", "keys", str(keys)], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    paths = json.loads(made.stdout.splitlines()[-1])
    assert (keys / "allowed" / "simulator.key").is_file()
    assert oct((keys / "server.key_secret").stat().st_mode & 0o777) == "0o600"
    ctx = zmq.Context()
    b = Bridge(tmp_path, "--platform", "null", "--curve", str(keys))
    s = None
    try:
        server_pub, _ = zmq.auth.load_certificate(paths["server_public"])
        intruder = ctx.socket(zmq.PUB)  # a key pair of its own, not in the allow-list
        intruder.curve_publickey, intruder.curve_secretkey = zmq.curve_keypair()
        intruder.curve_serverkey = server_pub
        plain = ctx.socket(zmq.PUB)  # no CURVE at all
        for sock in (intruder, plain):
            sock.setsockopt(zmq.LINGER, 0)
            sock.connect(b.endpoint)
        for i in range(80):
            intruder.send(_valid(i))
            plain.send(_valid(i))
            time.sleep(0.01)
        st = b.status()
        assert st["state"] == "PARKED" and st["received"] == 0
        assert st["auth_failures"] >= 1
        cfg_path = tmp_path / "sim.yaml"
        cfg_path.write_text(
            f"motion:\n  curve_secret_key: {paths['client_secret']}\n"
            f"  curve_server_key: {paths['server_public']}\n"
        )
        s = sim(b.endpoint, 2.0, cfg_path)  # a short run that ends normally
        b.wait_state("ENGAGING", 10.0)
        out, _ = s.communicate(timeout=20)
        assert s.returncode == 0 and b"connected=True" in out
        b.wait_state("PARKED", 10.0)
        assert b.terminate() == 0
    finally:
        kill(s, b.proc)
        b.close()
        ctx.destroy(linger=0)
    head, ticks, _ = b.read_log()
    assert head["curve"] is True
    assert any(r.get("event", "").endswith("->FADING: end of stream") for r in ticks)
    first = next(i for i, r in enumerate(ticks) if r["valid"] > 0)
    assert first > 100 and all(r["roll"] == 0.0 == r["lateral"] for r in ticks[:first])


@pytest.mark.parametrize(
    "argv,expect",
    [
        (["bridge", "--endpoint", "tcp://0.0.0.0:5999"], "--curve"),
        (["bridge", "--endpoint", "tcp://127.0.0.1:5999", "--control", "tcp://0.0.0.0:5998"],
         "loopback"),
        (["bridge", "--rate", "5"], "--rate"),
        (["bridge", "--udp", "nohost"], "--udp"),
        (["bridge", "--curve", "/nonexistent/keys"], "server.key_secret"),
        (["headless", "--duration", "0.1", "--motion", "bogus://x"], "--motion"),
    ],
)
def test_bad_options_exit_2_with_one_line(argv, expect, capsys) -> None:
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expect in err


def test_bad_config_and_busy_port_exit_2(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("bridge:\n  roll:\n    position: 0.9\n")  # wider than its monitor (0.7)
    assert cli_main(["bridge", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "monitor.roll.position" in err and len(err.strip().splitlines()) == 1
    bad.write_text("bridge:\n  stale_ms: -3\n")
    assert cli_main(["bridge", "--config", str(bad)]) == 2
    assert "bad.yaml:2: bridge.stale_ms" in capsys.readouterr().err
    port = free_port()
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen()
        code = cli_main(["bridge", "--endpoint", f"tcp://127.0.0.1:{port}", "--control",
                         f"tcp://127.0.0.1:{free_port()}"])
    assert code == 2 and "cannot bind" in capsys.readouterr().err


@pytest.mark.parametrize(
    "yaml,expect",
    [
        ("bridge:\n  roll:\n    jerk: 0\n", "bad.yaml:3: bridge.roll.jerk: 0 is out of range"),
        ("bridge:\n  lateral:\n    jerk: .nan\n", "bad.yaml:3: bridge.lateral.jerk: expected a"),
        ("bridge:\n  lateral:\n    jerk: 15.0\n",
         "bridge.monitor.lateral.jerk: 15.0 must be wider than the limit bridge.lateral.jerk"),
        # full acceleration must be reachable before the engage speed: 2^2 / (0.5 * 1.5)
        ("bridge:\n  lateral:\n    jerk: 5.0\n", "bridge.lateral.jerk: 5.0 is too small"),
        ("bridge:\n  max_seq_gap: 0\n", "bad.yaml:2: bridge.max_seq_gap: 0 is out of range"),
    ],
)
def test_bad_jerk_or_seq_gap_exit_2_with_one_line(tmp_path: Path, capsys, yaml: str,
                                                   expect: str) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml)
    assert cli_main(["bridge", "--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expect in err, err


def test_endpoint_locality() -> None:
    from io_devices.bridge import endpoint_is_local

    for ep in ("tcp://127.0.0.1:1", "tcp://localhost:1", "tcp://[::1]:1", "ipc:///tmp/x",
               "tcp://127.3.4.5:9", "tcp://lo:5"):
        assert endpoint_is_local(ep), ep
    for ep in ("tcp://*:1", "tcp://0.0.0.0:1", "tcp://192.168.1.4:1", "tcp://eth0:1",
               "pgm://x", "tcp://[::]:1"):
        assert not endpoint_is_local(ep), ep


def test_fault_latches_until_the_operator_resets_at_neutral(tmp_path: Path) -> None:
    """A sluggish platform (servo at 3 rad/s) cannot follow the engage ramp: the following
    error trips the outer monitor. FAULT stays latched while valid messages keep coming,
    the reset is refused until the platform is back at neutral, then PARKED."""
    yaml = BRIDGE_YAML + "  sim_omega: 3.0\n"
    b = Bridge(tmp_path, "--platform", "sim", yaml=yaml)
    s = None
    try:
        s = sim(b.endpoint, 30.0)
        st = b.wait_state("FAULT", 15.0)
        assert "following error" in st["fault"]
        refused = b.request("reset")
        assert refused["ok"] is False
        time.sleep(0.5)  # valid run messages keep arriving: still latched
        assert b.status()["state"] == "FAULT"
        s.kill()
        s.wait(5)
        deadline = time.monotonic() + 20.0
        while not (reply := b.request("reset"))["ok"]:
            assert time.monotonic() < deadline, reply
            time.sleep(0.1)
        assert b.status()["state"] == "PARKED"
        assert b.terminate() == 0
    finally:
        kill(s)
        b.close()
    head, ticks, _ = b.read_log()
    assert_within_limits(head, ticks)
    states = runs_of([r["state"] for r in ticks])
    assert states == ["PARKED", "ENGAGING", "FAULT", "PARKED"]
    i = [r["state"] for r in ticks].index("FAULT")
    after = [r for r in ticks[i:] if r["state"] == "FAULT"]
    assert abs(after[-1]["platform_lateral"]) < 0.3 and abs(after[-1]["lateral"]) < 1e-3
    assert "operator reset: reset: PARKED" in b.stderr()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP])
def test_sigint_or_sighup_while_parked_exits_0_at_once(tmp_path: Path, sig) -> None:
    """Ctrl-C, or a hangup (terminal closed, ssh dropped), asks for the fade; it does not
    kill the bridge."""
    b = Bridge(tmp_path, "--platform", "null")
    try:
        b.proc.send_signal(sig)
        assert b.proc.wait(10) == 0
    finally:
        b.close()
    head, ticks, foot = b.read_log()
    assert foot is not None and foot["state"] == "PARKED"
    assert all(r["roll"] == 0.0 for r in ticks)
    assert "stop requested" in b.stderr()


class _DeadStderr:
    """The operator's terminal or pipe is gone: every write fails with EPIPE."""

    def write(self, s: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_dead_stderr_never_stops_the_fade(tmp_path: Path) -> None:
    """Engage with stderr broken (each state change is announced on it), then stop: the loop
    keeps commanding the platform through the fade and parks, exit 0."""
    import threading

    from io_devices.bridge import BridgeProcess

    cfg = load_config(None).replace(**{
        "bridge.endpoint": f"tcp://127.0.0.1:{free_port()}",
        "bridge.control": f"tcp://127.0.0.1:{free_port()}",
        "bridge.platform": "null",
        "bridge.stale_ms": 300.0,
        "bridge.max_age_ms": 250.0,
    })
    log = tmp_path / "b.jsonl"
    bp = BridgeProcess(cfg.bridge, log_path=str(log), max_seconds=2.0, err=_DeadStderr())
    ctx = zmq.Context()
    stop = threading.Event()
    th = _publish_until(ctx, cfg.bridge.endpoint, stop, 0.05, 0.1)
    try:
        assert bp.run() == 0
    finally:
        stop.set()
        th.join(5)
        ctx.destroy(linger=0)
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    states = runs_of([r["state"] for r in lines if r["kind"] == "tick"])
    assert "ENGAGING" in states and states[-1] == "PARKED"
    assert lines[-1]["kind"] == "footer" and lines[-1]["state"] == "PARKED"


def _in_process_cfg(**over):
    """Defaults on free loopback ports; the stale gap and age limit as in BRIDGE_YAML."""
    return load_config(None).replace(**{
        "bridge.endpoint": f"tcp://127.0.0.1:{free_port()}",
        "bridge.control": f"tcp://127.0.0.1:{free_port()}",
        "bridge.platform": "sim",
        "bridge.stale_ms": 300.0,
        "bridge.max_age_ms": 250.0,
        **over,
    })


def _publish_until(ctx, endpoint: str, stop, roll: float, lateral: float, forge_at: float = -1.0,
                   ) -> threading.Thread:
    """A thread sending a valid run stream at 100 Hz until ``stop``; at ``forge_at`` s one
    message on the same socket with seq 2^64 - 1 (valid in every other respect)."""

    def publish() -> None:
        pub = ctx.socket(zmq.PUB)
        pub.setsockopt(zmq.LINGER, 0)
        pub.connect(endpoint)
        seq = 0
        t0 = time.monotonic()
        forged = False
        while not stop.is_set():
            if not forged and forge_at >= 0 and time.monotonic() - t0 >= forge_at:
                forged = True
                pub.send(encode({**msgpack.unpackb(_valid(seq, roll, lateral)), "seq": 2**64 - 1}))
            pub.send(_valid(seq, roll=roll, lateral=lateral))
            seq += 1
            time.sleep(0.01)
        pub.close()

    th = threading.Thread(target=publish, daemon=True)
    th.start()
    return th


def test_one_forged_huge_seq_does_not_fade_a_tracked_stream(tmp_path: Path) -> None:
    """Tracking a live stream, one message with seq 2^64 - 1 arrives: it is refused as a jump,
    and every later message of the stream is accepted; the bridge keeps TRACKING until the stop
    (before the window, the forged seq became the stream's last and the stream faded)."""
    from io_devices.bridge import BridgeProcess

    cfg = _in_process_cfg()
    log = tmp_path / "b.jsonl"
    bp = BridgeProcess(cfg.bridge, log_path=str(log), max_seconds=4.0, err=None)
    ctx = zmq.Context()
    stop = threading.Event()
    th = _publish_until(ctx, cfg.bridge.endpoint, stop, 0.05, 0.1, forge_at=2.5)
    try:
        assert bp.run() == 0
    finally:
        stop.set()
        th.join(5)
        ctx.destroy(linger=0)
    ticks = [json.loads(x) for x in log.read_text().splitlines()][1:-1]
    k_forged = next(r["k"] for r in ticks if "rejects" in r)
    assert ticks[k_forged]["rejects"] == {"seq_jump": 1}
    assert ticks[k_forged]["state"] == "TRACKING"
    k_stop = next(r["k"] for r in ticks if "stop requested" in r.get("event", ""))
    assert k_stop * 0.005 >= 4.0 - 1e-9  # the first fade is the stop, not the forged seq
    assert all(r["state"] == "TRACKING" for r in ticks[k_forged:k_stop])
    assert all("rejects" not in r for r in ticks[k_forged + 1:])
    # the stream's messages keep being accepted: about two valid ones every four ticks
    assert ticks[k_stop]["valid"] - ticks[k_forged]["valid"] >= 0.35 * (k_stop - k_forged)


# --- an unexpected error inside the bridge's loop: the last-resort fade


class _CoreFailsMidMotion(BridgeCore):
    """A bug in the core: its step raises once it has been ENGAGING for ``after`` ticks
    (both axes are then moving towards the command)."""

    def __init__(self, s, after: int) -> None:
        super().__init__(s)
        self.after = after
        self.engaging = 0

    def step(self, t, results=(), feedback=None):
        if self.state == "ENGAGING":
            self.engaging += 1
            if self.engaging > self.after:
                raise ZeroDivisionError("injected fault in the core")
        return super().step(t, results, feedback)


class _SimFailsAfter(SimPlatform):
    """The simulated platform, whose ``command`` or ``feedback`` raises after ``n`` calls;
    it counts the commands it took (and keeps following them)."""

    def __init__(self, dt: float, fail: str, n: int) -> None:
        super().__init__(dt)
        self.fail, self.n, self.commands, self.feedbacks = fail, n, 0, 0

    def command(self, tick, stamp_ns, out) -> None:
        if self.fail == "command" and self.commands >= self.n:
            raise OSError(5, "injected fault in the platform's link")
        self.commands += 1
        super().command(tick, stamp_ns, out)

    def feedback(self):
        self.feedbacks += 1
        if self.fail == "feedback" and self.feedbacks > self.n:
            raise ValueError("injected fault in the platform's feedback")
        return super().feedback()


def _run_with_fault(tmp_path: Path, fault: str):
    """A real bridge (sockets, sim platform, log) tracking a stream towards roll 0.5 rad,
    lateral -1.5 m; ``fault`` strikes mid-engage. Returns (status, log lines, stderr, bp)."""
    import io

    from io_devices.bridge import BridgeProcess

    cfg = _in_process_cfg()
    log = tmp_path / "b.jsonl"
    err = io.StringIO()
    bp = BridgeProcess(cfg.bridge, log_path=str(log), max_seconds=20.0, err=err)
    after = 160  # ticks of ENGAGING (0.8 s): roll and lateral at speed
    if fault == "core":
        bp.core = _CoreFailsMidMotion(bp.settings, after)
    elif fault == "validator":
        real = bp.validator.check
        calls = [0]

        def check(data, now_ns):
            calls[0] += 1
            if calls[0] > 10 + after // 2:  # a message every other tick
                raise KeyError("injected fault in the validator")
            return real(data, now_ns)

        bp.validator.check = check
    else:  # platform feedback or command: the sim platform itself fails
        bp.platform = _SimFailsAfter(bp.settings.dt, fault, 20 + after)
    ctx = zmq.Context()
    stop = threading.Event()
    th = _publish_until(ctx, cfg.bridge.endpoint, stop, 0.5, -1.5)
    try:
        code = bp.run()
    finally:
        stop.set()
        th.join(5)
        ctx.destroy(linger=0)
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    return code, lines, err.getvalue(), bp


def _steps_within_limits(head: dict, ticks: list[dict]) -> None:
    """Each tick and each change over a tick within the header's limits (the fade's samples
    lie on a smooth plan: its changes are means of derivatives within the limits)."""
    dt = 1.0 / head["rate_hz"]
    assert [r["k"] for r in ticks] == list(range(ticks[0]["k"], ticks[0]["k"] + len(ticks)))
    tol = 1 + 1e-9
    for axis, vel, acc in (("roll", "roll_rate", "roll_acc"),
                           ("lateral", "lateral_vel", "lateral_acc")):
        lim = head["limits"][axis]
        for r0, r1 in zip(ticks, ticks[1:]):
            assert abs(r1[axis]) <= lim["position"] * tol
            assert abs(r1[vel]) <= lim["velocity"] * tol
            assert abs(r1[acc]) <= lim["acceleration"] * tol
            assert abs(r1[axis] - r0[axis]) / dt <= lim["velocity"] * tol, (axis, r1["k"])
            assert abs(r1[vel] - r0[vel]) / dt <= lim["acceleration"] * tol, (axis, r1["k"])
            assert abs(r1[acc] - r0[acc]) / dt <= lim["jerk"] * tol, (axis, r1["k"])


@pytest.mark.parametrize("fault", ["core", "validator", "feedback"])
def test_an_error_in_the_loop_fades_to_neutral_within_the_limits(tmp_path: Path,
                                                                 fault: str) -> None:
    """A bug raises inside the loop mid-engage (in the core's step, in the validator, in the
    platform's feedback): one line on stderr, an error record in the log, then the platform is
    commanded every tick from its last pose to exactly neutral, each step within position,
    velocity, acceleration and jerk; exit 3. Before, the exception left the platform where
    it was (and moving)."""
    code, lines, err, bp = _run_with_fault(tmp_path, fault)
    assert code == 3
    head = lines[0]
    i_err = next(i for i, r in enumerate(lines) if r["kind"] == "error")
    rec = lines[i_err]
    assert "injected fault" in rec["error"] and rec["exit"] == 3
    assert rec["action"] == "last-resort fade" and "Traceback" in rec["traceback"]
    before = [r for r in lines[1:i_err] if r["kind"] == "tick"]
    fade = [r for r in lines[i_err + 1:] if r["kind"] == "tick"]
    assert before[-1]["state"] == "ENGAGING"
    assert abs(before[-1]["lateral_vel"]) > 0.5 and abs(before[-1]["roll_rate"]) > 0.1
    assert fade and all(r["rescue"] and r["state"] == "FAULT" for r in fade)
    assert fade[0]["k"] == before[-1]["k"] + 1  # no tick without a command
    _steps_within_limits(head, [before[-1], *fade])
    last = fade[-1]
    assert (last["roll"], last["roll_rate"], last["roll_acc"]) == (0.0, 0.0, 0.0)
    assert (last["lateral"], last["lateral_vel"], last["lateral_acc"]) == (0.0, 0.0, 0.0)
    assert lines[-1]["kind"] == "footer" and lines[-1]["exit"] == 3
    assert "injected fault" in lines[-1]["error"]
    # the operator reads one line about the error (no traceback), then the end of the fade
    said = [x for x in err.splitlines() if "injected fault" in x]
    assert len(said) == 1 and "internal error" in said[0] and "Traceback" not in err
    assert err.splitlines()[-1].endswith("last-resort fade: at neutral; exiting (3)")
    if fault == "feedback":  # the platform still took every command of the fade
        # the tick whose feedback failed was commanded: the last resort logged it
        assert before[-1]["logged_by"] == "last resort"
        assert bp.platform.commands == before[-1]["k"] + 1 + len(fade)
        assert "platform_roll" not in fade[0]
        assert abs(bp.platform.x["lateral"]) < 0.02  # the servo followed it home
    else:
        assert abs(fade[-1]["platform_lateral"]) < 0.02


def test_a_platform_that_fails_on_a_command_is_reported_and_not_commanded_again(
    tmp_path: Path,
) -> None:
    """The platform's command raises: nothing can be commanded; one line says so, the log
    records it, the bridge exits 4 and never calls the platform's command again."""
    code, lines, err, bp = _run_with_fault(tmp_path, "command")
    assert code == 4
    assert bp.platform.commands == 20 + 160  # the failing call was the last one
    rec = next(r for r in lines if r["kind"] == "error")
    assert rec["where"] == "platform.command" and rec["exit"] == 4
    assert "injected fault in the platform's link" in rec["error"]
    assert not any(r.get("rescue") for r in lines)
    said = [x for x in err.splitlines() if "injected fault" in x]
    assert len(said) == 1 and "platform error (command)" in said[0]
    assert "last command stands" in said[0] and "Traceback" not in err
    assert lines[-1]["kind"] == "footer" and lines[-1]["exit"] == 4


class _CoreSendsNaN(BridgeCore):
    """A bug that puts a NaN pose on the platform, then raises on the next tick."""

    def __init__(self, s) -> None:
        super().__init__(s)
        self.engaging = 0

    def step(self, t, results=(), feedback=None):
        if self.engaging >= 50:
            raise RuntimeError("injected fault after a NaN pose")
        out = super().step(t, results, feedback)
        if out.state == "ENGAGING":
            self.engaging += 1
            if self.engaging == 50:
                out.roll = float("nan")
        return out


def test_no_fade_from_a_pose_that_is_not_a_number(tmp_path: Path) -> None:
    """The last pose the platform took is NaN: there is no pose to fade from. One line says
    so and the bridge exits 4 at once (it does not command NaN forever)."""
    import io

    from io_devices.bridge import BridgeProcess

    cfg = _in_process_cfg()
    err = io.StringIO()
    bp = BridgeProcess(cfg.bridge, log_path=str(tmp_path / "b.jsonl"), max_seconds=20.0,
                       err=err)
    bp.core = _CoreSendsNaN(bp.settings)
    ctx = zmq.Context()
    stop = threading.Event()
    th = _publish_until(ctx, cfg.bridge.endpoint, stop, 0.5, -1.5)
    try:
        t_start = time.monotonic()
        code = bp.run()
        assert time.monotonic() - t_start < 10.0
    finally:
        stop.set()
        th.join(5)
        ctx.destroy(linger=0)
    assert code == 4
    assert "not a number" in err.getvalue() and "Traceback" not in err.getvalue()
