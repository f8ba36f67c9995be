"""The bridge's status stream (``bridge.status``): a simulator on another host cannot reach
the loopback control socket, so it learns the platform's state from a PUB stream (10 Hz and at
every change, CURVE like the motion stream) — the readiness handshake of issue 11, part 1,
across hosts. Here on loopback, with the control socket pointed at a port nobody holds so that
the state can only have come from the stream."""

from __future__ import annotations

import json
import time

import pytest
import zmq
import zmq.auth
from motion_setup import Bridge, free_port

from app.cli import main
from io_devices.bridge import make_keys
from io_devices.config import Motion
from io_devices.motion import StatusStream


def _lab(tmp_path, status: str, **motion: str) -> str:
    lab = tmp_path / "lab.yaml"
    extra = "".join(f", {k}: '{v}'" for k, v in motion.items())
    lab.write_text(f"bridge: {{control: 'tcp://127.0.0.1:{free_port()}'}}\n"
                   f"motion: {{status: '{status}'{extra}}}\n")
    return str(lab)


def test_a_run_waits_for_tracking_told_by_the_status_stream(tmp_path, capsys):
    sport = free_port()
    b = Bridge(tmp_path, "--platform", "sim", "--status", f"tcp://127.0.0.1:{sport}")
    try:
        head, _, _ = b.read_log()
        assert head["status"] == f"tcp://127.0.0.1:{sport}"
        rc = main(["headless", "--realtime", "--duration", "2", "--motion", b.endpoint,
                   "--config", _lab(tmp_path, f"tcp://127.0.0.1:{sport}"), "--json"])
        res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert rc == 0 and res["complete"]
        t = res["timing"]
        assert t["platform_states"][0][1] == "TRACKING" and t["platform_ready_s"] > 0.5
        assert not t["platform_left_tracking"]
    finally:
        b.close()


def test_no_status_stream_means_no_run_and_names_where_it_asked(tmp_path, capsys):
    b = Bridge(tmp_path, "--platform", "sim")  # a bridge, but without a status stream
    try:
        where = f"tcp://127.0.0.1:{free_port()}"
        rc = main(["headless", "--realtime", "--duration", "2", "--motion", b.endpoint,
                   "--config", _lab(tmp_path, where)])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1, err
        assert f"no bridge answers on {where} (motion.status)" in err[0]
        assert b.status()["state"] in ("PARKED", "ENGAGING", "FADING")  # never ran a run
    finally:
        b.close()


def test_with_curve_only_a_simulator_with_an_allowed_key_hears_the_state(tmp_path):
    keys = make_keys(str(tmp_path / "keys"))
    sport = free_port()
    ctx = zmq.Context()  # before the bridge: nothing between its start and the try
    b = Bridge(tmp_path, "--platform", "null", "--curve", str(tmp_path / "keys"), "--status",
               f"tcp://127.0.0.1:{sport}")
    try:
        pub, sec = zmq.auth.load_certificate(keys["client_secret"])
        server, _ = zmq.auth.load_certificate(keys["server_public"])
        allowed = StatusStream(ctx, f"tcp://127.0.0.1:{sport}", (pub, sec, server))
        assert allowed.ask(3.0) == "PARKED"
        other = zmq.auth.create_certificates(str(tmp_path), "stranger")[1]
        spub, ssec = zmq.auth.load_certificate(other)
        stranger = StatusStream(ctx, f"tcp://127.0.0.1:{sport}", (spub, ssec, server))
        plain = StatusStream(ctx, f"tcp://127.0.0.1:{sport}", None)
        assert stranger.ask(1.0) is None and plain.ask(1.0) is None
        for s in (allowed, stranger, plain):
            s.close()
    finally:
        b.close()
        ctx.destroy(linger=0)


def test_a_bridge_that_falls_silent_is_a_state_unknown_within_a_second_and_a_bit(tmp_path):
    sport = free_port()
    ctx = zmq.Context()
    b = Bridge(tmp_path, "--platform", "null", "--status", f"tcp://127.0.0.1:{sport}")
    try:
        s = StatusStream(ctx, f"tcp://127.0.0.1:{sport}", None)
        assert s.ask(3.0) == "PARKED"
        assert not s.poll()  # nothing changed
        b.proc.kill()
        b.proc.wait(5)
        t0 = time.monotonic()
        while not s.poll():
            assert time.monotonic() - t0 < 3.0, "still PARKED with the bridge gone"
            time.sleep(0.02)
        assert s.state is None and s.reason == "no status for 1 s"
        assert time.monotonic() - t0 >= StatusStream.SILENT_S - 0.15
    finally:
        b.close()
        ctx.destroy(linger=0)  # closes the stream's socket too


@pytest.mark.parametrize("endpoint", ["tcp://0.0.0.0:5599", "tcp://*:5599"])
def test_a_status_stream_to_the_network_needs_curve(tmp_path, capsys, endpoint):
    rc = main(["bridge", "--status", endpoint, "--endpoint", f"tcp://127.0.0.1:{free_port()}",
               "--control", f"tcp://127.0.0.1:{free_port()}", "--platform", "null"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert f"bridge.status {endpoint}: not a loopback address" in err[0] and "--curve" in err[0]


def test_the_simulator_side_key_defaults_to_the_control_socket():
    assert Motion().status == ""


def test_pre_positioning_listens_where_the_run_will(tmp_path):
    """A session's trigger screen pre-positions before ``prepare``: the channel it opens is
    the one the config names (the status stream), not the loopback control socket, which a
    bridge on another host never answers."""
    from app.config import load_config
    from io_devices.motion import MotionPublisher

    sport = free_port()
    cfg = load_config(_lab(tmp_path, f"tcp://127.0.0.1:{sport}"))
    b = Bridge(tmp_path, "--platform", "null", "--status", f"tcp://127.0.0.1:{sport}")
    pub = MotionPublisher(b.endpoint, cfg, persistent=True)
    try:
        pub.pre_position(cfg)
        assert isinstance(pub.link, StatusStream)
        assert pub.link.ask(3.0) in ("PARKED", "ENGAGING")
    finally:
        pub.shutdown()
        b.close()
