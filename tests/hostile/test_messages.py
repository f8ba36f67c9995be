"""Issue 13, finding 13: the messages. ``rate_hz: 1e6`` said "expected a number, got '1e6'"
(YAML 1.1 wants 1.0e+6; lrsim now reads the form everyone writes), a list where a number
belongs printed ``_Loc(value=...)``, argparse usage errors took 3-5 lines (now one:
``lrsim X: error: ... (see lrsim X --help)``), and a long value was printed whole."""

from __future__ import annotations

import pytest
from limited import lrsim

from app.config import load_config
from plant.errors import ConfigError
from sessions.config import parse_located

LIMIT_S = 30.0


@pytest.mark.parametrize("text, value", [
    ("1e2", 100.0), ("2E2", 200.0), ("-1e-3", -1e-3), ("+5e1", 50.0), ("1.5e2", 150.0),
    ("1_0e1", 100.0), ("1.0e+2", 100.0), ("100", 100),
])
def test_exponent_floats_are_read_as_numbers(text, value):
    got = parse_located(f"a: {text}\n", "u.yaml").value["a"].value
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize("text", ["'1e2'", "1e", "e5", "1e2x", "0x1e2"])
def test_what_is_not_an_exponent_float_stays_what_it_was(text):
    got = parse_located(f"a: {text}\n", "u.yaml").value["a"].value
    assert not isinstance(got, float)


def test_1e6_reaches_the_range_check(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("timing:\n  duration_s: 1e2\n  rate_hz: 1e6\n")
    with pytest.raises(ConfigError) as exc:
        load_config(f)
    assert str(exc.value) == (f"{f}:3: timing.rate_hz: 1000000.0 is out of range "
                              "(must be <= 1000.0)")
    f.write_text("timing:\n  duration_s: 1e2\n")
    assert load_config(f).timing.duration_s == 100.0


@pytest.mark.parametrize("text, expected", [
    ("timing:\n  rate_hz: [1, 2]\n", ":2: timing.rate_hz: expected a number, got [1, 2]"),
    ("timing:\n  rate_hz: {a: [1]}\n", ":2: timing.rate_hz: expected a number, got {'a': [1]}"),
    ("pilot:\n  model: [FB]\n", ":2: pilot.model: expected text, got ['FB']"),
    ("remnant:\n  enabled: [true]\n", ":2: remnant.enabled: expected true or false, got [True]"),
    ("timing:\n  rate_hz: '100'\n", ":2: timing.rate_hz: expected a number, got '100' (write "
                                    "the number without quotes)"),
    ("disturbance:\n  harmonics: [" + ", ".join(["[3]"] * 40) + "]\n",
     ":2: disturbance.harmonics[0]: expected a whole number, got [3]"),
    ("target:\n  onsets_s: " + "[1, " * 30 + "1" + "]" * 30 + "\n",
     ":2: target.onsets_s[1]: expected a number, got [1, [1, [1, [1, [1, [1, [1, [1, [1, [1, "),
])
def test_a_wrong_shape_is_shown_plainly_and_short(tmp_path, text, expected):
    f = tmp_path / "c.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_config(f)
    msg = str(exc.value)
    assert msg.startswith(f"{f}{expected}"), msg
    assert "_Loc" not in msg and len(msg) < len(str(f)) + 200


def test_a_long_text_value_is_cut_in_the_message(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("display:\n  scene: " + "x" * 100_000 + "\n")
    line = lrsim("config", "--config", str(f), timeout=LIMIT_S).one_line_refusal()
    assert line.startswith(f"lrsim config: {f}:2: display.scene: 'xxxxx")
    assert len(line) < 300 and "..." in line
    f.write_text("pilot:\n  model: " + "x" * 100_000 + "\n")
    line = lrsim("config", "--config", str(f), timeout=LIMIT_S).one_line_refusal()
    assert line == (f"lrsim config: {f}:2: pilot.model: 100000 characters is too long (at most "
                    "4096)")


@pytest.mark.parametrize("args, expected", [
    (("headless", "--duration", "x"), "lrsim headless: error: argument --duration: invalid "
                                      "float value: 'x' (see lrsim headless --help)"),
    (("headless", "--nope"), "lrsim: error: unrecognized arguments: --nope (see lrsim --help)"),
    (("bench", "core", "--pade", "x"), "lrsim bench core: error: argument --pade: invalid int "
                                       "value: 'x' (see lrsim bench core --help)"),
    (("export",), "lrsim export: error: the following arguments are required: "),
    (("run", "--input", "telepathy"), "lrsim run: error: argument --input: invalid choice: "),
])
def test_usage_errors_are_one_line(args, expected):
    line = lrsim(*args, timeout=LIMIT_S).one_line_refusal()
    assert line.startswith(expected), line
    assert len(lrsim(*args, timeout=LIMIT_S).err_lines) == 1
