"""Configuration: packaged defaults, user overrides, and errors that name file, line and key."""

from __future__ import annotations

import subprocess
import sys

import pytest

from app.config import Config, ConfigError, from_dict, load_config, to_dict


def test_packaged_yaml_equals_dataclass_defaults():
    assert load_config() == Config()


def test_round_trip_through_dict(cfg):
    assert from_dict(to_dict(cfg)) == cfg


def test_user_file_overrides_one_value(tmp_path):
    f = tmp_path / "u.yaml"
    f.write_text("pilot:\n  model: FB\n  K_e_y: 0.12\nremnant: {enabled: false}\n")
    c = load_config(f)
    assert (c.pilot.model, c.pilot.K_e_y, c.remnant.enabled) == ("FB", 0.12, False)
    assert c.pilot.K_e_phi == 2.5 and c.pilot.sets["RLFF"].K_t_y == 1.0


@pytest.mark.parametrize(
    "text, expected",
    [
        ("pilot:\n  modle: FB\n", "u.yaml:2: unknown key 'pilot.modle'"),
        ("timing:\n  rate_hz: fast\n", "u.yaml:2: timing.rate_hz: expected a number, got 'fast'"),
        ("timing:\n  rate_hz: -5\n", "u.yaml:2: timing.rate_hz: -5 is out of range"),
        ("remnant:\n  enabled: 1\n", "u.yaml:2: remnant.enabled: expected true or false"),
        ("pilot:\n  model: XX\n", "pilot.model: 'XX' is not one of FB, RFF, LFF, RLFF"),
        ("timing: [1, 2\n", "u.yaml:2: malformed YAML"),
        ("display:\n  scene: 3d\n", "display.scene: '3d' is not one of outside, schematic"),
        ("target:\n  onsets_s: [10]\n", "onsets_s and directions must have equal length"),
        ("- 1\n- 2\n", "u.yaml:1: the top level must be a mapping"),
        ("stick:\n  gain: .nan\n", "stick.gain: expected a finite number"),
    ],
)
def test_bad_values_are_named(tmp_path, text, expected):
    f = tmp_path / "u.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(f)
    assert expected in str(err.value)


def test_missing_file():
    with pytest.raises(ConfigError, match="no such config file"):
        load_config("/nonexistent/lrsim.yaml")


def test_replace_validates(cfg):
    assert cfg.replace(**{"pilot.model": "LFF"}).pilot.model == "LFF"
    with pytest.raises(ConfigError, match="unknown key"):
        cfg.replace(**{"pilot.nope": 1})
    with pytest.raises(ConfigError, match="out of range"):
        cfg.replace(**{"timing.rate_hz": 0.0})


def test_cli_reports_bad_config_in_one_line_exit_2(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("helicopter:\n  K_c_y: nine\n")
    r = subprocess.run(
        [sys.executable, "-m", "app", "headless", "--config", str(f), "--duration", "1"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert f"{f}:2: helicopter.K_c_y: expected a number, got 'nine'" in lines[0]


def test_cli_config_prints_resolved_yaml(tmp_path):
    f = tmp_path / "u.yaml"
    f.write_text("stick: {gain: 2.5}\n")
    r = subprocess.run(
        [sys.executable, "-m", "app", "config", "--config", str(f)], capture_output=True, text=True
    )
    assert r.returncode == 0
    import yaml

    tree = yaml.safe_load(r.stdout)
    assert tree["stick"]["gain"] == 2.5 and tree["pilot"]["K_e_phi"] == 2.5
    assert from_dict(tree) == load_config(f)
