"""Issue 13, findings 8 and 9: every size that input controls is bounded, and every numeric
flag that is out of its range is one line with exit 2. Before: ``timing.rate_hz: 1.0e+9``
with ``--record`` took more than 3 GB (the recorder's ring is sized from the rate),
``reproduce fig6 --step 1e-9`` more than 3 GB, ``timing.duration_s: 1e9`` was accepted from a
config though the CLI caps a run at a day; ``--screenshot-at nan``, ``run --joystick -1``,
``rate_hz: 1.0e+300`` and ``bench core --pade -1`` / ``1000`` ended in a traceback. Each case
is a real process under a timeout and a 3 GB address-space cap (tests/hostile/limited.py)."""

from __future__ import annotations

import pytest
from limited import lrsim

LIMIT_S = 30.0


def _config(tmp_path, text: str):
    f = tmp_path / "c.yaml"
    f.write_text(text)
    return str(f)


@pytest.mark.parametrize("text, expected", [
    ("timing:\n  rate_hz: 1.0e+9\n", ":2: timing.rate_hz: 1000000000.0 is out of range "
                                     "(must be <= 1000.0)"),
    ("timing:\n  rate_hz: 1.0e+300\n", ":2: timing.rate_hz: 1e+300 is out of range "
                                       "(must be <= 1000.0)"),
    ("timing:\n  rate_hz: 1e400\n", ":2: timing.rate_hz: expected a finite number, got inf"),
    ("timing:\n  duration_s: 1e9\n", ":2: timing.duration_s: 1000000000.0 is out of range "
                                     "(must be <= 86400.0)"),
    ("timing:\n  measurement_start_s: 1e12\n", ":2: timing.measurement_start_s: "
                                               "1000000000000.0 is out of range"),
    ("input:\n  joystick: 99999999999999999999\n", ":2: input.joystick: 99999999999999999999 is "
                                                  "out of range (at most 1e+09 in size)"),
    ("disturbance:\n  harmonics: [" + ", ".join(["3"] * 1001) + "]\n",
     ":2: disturbance.harmonics: 1001 items is too many (at most 1000)"),
    ("pilot:\n  K_e_phi: 1e300\n", ":2: pilot.K_e_phi: 1e+300 is out of range (at most 1e+09"),
    ("disturbance:\n  gain: 1e5\n", ":2: disturbance.gain: 100000.0 is out of range (must be "
                                    "<= 90.0)"),
])
def test_config_sizes_are_bounded(tmp_path, text, expected):
    f = _config(tmp_path, text)
    line = lrsim("headless", "--duration", "1", "--record", str(tmp_path / "r.lrrun"),
                 "--config", f, timeout=LIMIT_S).one_line_refusal()
    assert line.startswith(f"lrsim headless: {f}{expected}"), line
    assert not (tmp_path / "r.lrrun").exists()


def test_the_highest_rate_still_records(tmp_path):
    """1 kHz (the bound) is a real rate: its delays are whole ticks and it records."""
    f = _config(tmp_path, "timing:\n  rate_hz: 1000.0\n")
    r = lrsim("headless", "--duration", "6", "--record", str(tmp_path / "r.lrrun"),
              "--config", f, "--json", timeout=120)
    assert r.code == 0, r.stderr
    assert '"ticks":6000' in r.stdout


def test_a_protocol_with_1e20_runs_is_bounded(tmp_path):
    from limited import python

    f = tmp_path / "p.yaml"
    f.write_text("measurement:\n  runs: 99999999999999999999\n")
    r = python(
        "import sys\n"
        "from plant.errors import ConfigError\n"
        "from sessions.session import load_protocol\n"
        "try:\n"
        "    load_protocol(sys.argv[1])\n"
        "except ConfigError as exc:\n"
        "    print(exc, file=sys.stderr); sys.exit(2)\n", str(f), timeout=LIMIT_S)
    assert r.one_line_refusal() == (f"{f}:2: measurement.runs: 99999999999999999999 is out of "
                                    "range (must be <= 10000000)")


@pytest.mark.parametrize("args, expected", [
    (("reproduce", "fig6", "--step", "1e-9", "--no-plot"),
     "lrsim reproduce: --step 1e-09: 1e+10 levels up to --max 10 is too many (at most 1000: "
     "--step >= 0.01)"),
    (("bench", "core", "--pade", "-1"), "lrsim bench: --pade -1: must be within 1..12"),
    (("bench", "core", "--pade", "1000"), "lrsim bench: --pade 1000: must be within 1..12"),
    (("bench", "core", "--repeats", "0"), "lrsim bench: --repeats 0: must be within 1..1000"),
    (("bench", "core", "--repeats", "1000000000"),
     "lrsim bench: --repeats 1000000000: must be within 1..1000"),
    (("headless", "--rt-priority", "2147483648"),
     "lrsim headless: --rt-priority 2147483648: must be within 0..99"),
    (("headless", "--rt-priority", "100"),
     "lrsim headless: --rt-priority 100: must be within 0..99"),
    (("headless", "--rt-priority", "-1"), "lrsim headless: --rt-priority -1: must be within 0..99"),
    (("run", "--rt-priority", "100"), "lrsim run: --rt-priority 100: must be within 0..99"),
    (("run", "--joystick", "-1"), "lrsim run: --joystick -1: must be within 0..255 (lrsim "
                                  "devices lists them)"),
    (("run", "--axis", "99999999999"), "lrsim run: --axis 99999999999: must be within 0..255"),
    (("headless", "--duration", "1e9"), "lrsim headless: --duration 1000000000.0: must be > 0 s "
                                        "and at most a day"),
    (("headless", "--duration", "nan"), "lrsim headless: --duration nan: must be > 0 s"),
    (("preflight", "--rt-priority", "1000000000000"),
     "lrsim preflight: --rt-priority 1000000000000: must be within 0..99"),
    (("preflight", "--joystick", "-5"), "lrsim preflight: --joystick -5: must be within 0..255"),
    (("bench", "record", "--realtime-s", "nan"),
     "lrsim bench: --realtime-s nan: must be within 0..3600 s"),
    (("bench", "record", "--realtime-s", "1e12"),
     "lrsim bench: --realtime-s 1000000000000.0: must be within 0..3600 s"),
    (("bench", "identify", "--alt-runs", "1000000"),
     "lrsim bench: --runs 40 --alt-runs 1000000: --runs 1..200, --alt-runs 1..200"),
])
def test_numeric_flags_out_of_range_are_one_line(tmp_path, args, expected):
    line = lrsim(*_with_out(args, tmp_path), timeout=LIMIT_S).one_line_refusal()
    assert line.startswith(expected), line


def _with_out(args: tuple, tmp_path) -> tuple:
    return (*args, "--out", str(tmp_path / "o")) if args[0] == "reproduce" else args


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e308", "-1", "1e5"])
@pytest.mark.parametrize("command", ["run", "replay"])
def test_screenshot_at_out_of_range_is_one_line(tmp_path, command, value):
    args = ["--screenshots", str(tmp_path / "shots"), f"--screenshot-at={value}"]
    if command == "replay":
        rec = tmp_path / "r.lrrun"
        made = lrsim("headless", "--duration", "1", "--record", str(rec), timeout=120)
        assert made.code == 0, made.stderr
        args = [str(rec), *args]
    else:
        args = ["--input", "model", *args]
    line = lrsim(command, *args, timeout=LIMIT_S).one_line_refusal()
    assert f"--screenshot-at {float(value):g}: a run time must be within 0..86400 s" in line
