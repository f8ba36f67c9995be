"""Issue 13, finding 12: values that were accepted without a word. A config whose run ends
before its measurement window, onsets out of order or past the run, and pilot gains whose
closed loop is unstable (gains of 1000 flew to max|e_y| 3.9e7 m) are refused at config time
with file:line and key; a run that diverges anyway ends as "diverged"; a run from the CLI
that is shorter than its run-in says that its measures are null."""

from __future__ import annotations

import json

import numpy as np
import pytest
from limited import lrsim

from app.config import load_config
from app.runs import RunSpec, fly
from pilot_models.batch import simulate
from plant import channels as ch
from plant.errors import ConfigError

LIMIT_S = 30.0


def _load(tmp_path, text: str):
    f = tmp_path / "c.yaml"
    f.write_text(text)
    return f, load_config(f)


@pytest.mark.parametrize("text, expected", [
    ("timing:\n  duration_s: 3.0\n",
     ":2: timing.duration_s: the run (3 s) ends before its measurement window starts "
     "(timing.measurement_start_s 5 s): no RMS(e_y) or max|e_y| could be measured"),
    ("timing:\n  measurement_start_s: 60.0\n",
     ":2: timing.measurement_start_s: the run (60 s) ends before its measurement window"),
    ("target:\n  onsets_s: [35.0, 10.0]\n",
     ":2: target.onsets_s[1]: 10 s is not after the onset before it (35 s): onsets must rise"),
    ("target:\n  onsets_s:\n    - 10.0\n    - 75.0\n",
     ":4: target.onsets_s[1]: 75 s is not within the run (0 to timing.duration_s 60 s)"),
    ("target:\n  onsets_s: [-1.0, 35.0]\n", ":2: target.onsets_s[0]: -1 s is not within the run"),
    ("pilot:\n  K_e_phi: 1000\n", ":2: pilot.K_e_phi: the model pilot's closed loop with set FB "
                                  "is unstable: pole s = "),
    ("pilot:\n  K_e_y: 1000\n", ":2: pilot.K_e_y: the model pilot's closed loop with set FB is "
                                "unstable"),
    ("pilot:\n  sets:\n    WILD: {K_t_y: 0.0, K_t_phi: 10.0}\n",
     ":3: pilot.sets.WILD.K_t_phi: the model pilot's closed loop with set WILD is unstable"),
])
def test_doubtful_values_are_refused_at_the_key_written(tmp_path, text, expected):
    f = tmp_path / "c.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_config(f)
    assert str(exc.value).startswith(f"{f}{expected}"), str(exc.value)


def test_a_short_trial_run_from_the_config_keeps_the_packaged_onsets(tmp_path):
    """duration_s: 1 with the packaged onsets (10, 35 s) is a short trial run, not a typo:
    the onsets the user did not write may lie past it."""
    _, cfg = _load(tmp_path, "timing: {duration_s: 1.0, measurement_start_s: 0.2}\n")
    assert cfg.target.onsets_s == (10.0, 35.0)


def test_the_packaged_sets_are_stable_and_the_pole_is_named(tmp_path):
    from pilot_models.theory import unstable_pole

    cfg = load_config()
    for name in cfg.pilot.sets:
        assert unstable_pole(cfg, name) is None
    with pytest.raises(ConfigError, match=r"\|z\| = 1\.1\d+ > 1 at 100 Hz"):
        _load(tmp_path, "pilot: {K_e_phi: 1000}\n")


@pytest.mark.parametrize("key, value", [("pilot.K_e_y", 0.17), ("pilot.K_e_y", 0.185),
                                        ("pilot.K_e_y", 0.19),
                                        ("pilot.K_e_phi", 3.5), ("pilot.K_e_phi", 3.8)])
def test_the_closed_loop_poles_predict_the_simulated_loop(cfg, key, value):
    """The poles against the simulated loop itself (the batch kernel, no remnant, the stick
    clamp out of reach, 1 mm repositions to start it): once they are over, the envelope of e_y
    grows or decays by |z| per tick, as the dominant pole says (within 2e-5 per tick:
    measured 3e-6; 0.185 is 4.7e-4 past the unit circle)."""
    from pilot_models.theory import closed_loop_poles, unstable_pole

    c = cfg.replace(**{key: value, "remnant.enabled": False, "stick.gain": 1e9,
                       "timing.duration_s": 200.0, "disturbance.gain": 0.0,
                       "target.distance_m": 1e-3})
    z = closed_loop_poles(c, "FB")
    zmax = float(np.max(np.abs(z)))
    e = np.abs(simulate(c, "FB")[:, ch.E_Y])
    # peaks over 10 s windows from 80 s on (after the repositions of 10-50 s)
    rate = c.timing.rate_hz
    peaks = np.array([e[int(t * rate):int((t + 10) * rate)].max() for t in range(80, 190, 10)])
    growth = np.exp(np.polyfit(np.arange(peaks.size) * 10 * rate, np.log(peaks), 1)[0])
    assert growth == pytest.approx(zmax, abs=2e-5)
    assert (unstable_pole(c, "FB") is None) == (zmax < 1.0) == (peaks[-1] < peaks[0])


def test_a_run_that_diverges_anyway_ends_as_diverged(cfg):
    """An unstable pilot built in code (the config file would refuse it): the run ends as
    "diverged" at 1 km of e_y instead of flying on to 10^7 m."""
    c = cfg.replace(**{"pilot.K_e_y": 1000.0})
    out = fly(RunSpec(c, input="model", seed=0))
    assert not out.complete and out.reason.startswith("diverged (|e_y| ")
    assert out.ticks < c.timing.ticks()
    assert out.metrics["max_ey_m"] < 2e3


def test_a_cli_run_shorter_than_its_run_in_says_so():
    r = lrsim("headless", "--duration", "2", "--json", timeout=LIMIT_S)
    assert r.code == 0, r.stderr
    assert r.err_lines == [
        "lrsim: warning: the run (2 s) ends before the measurement window starts "
        "(timing.measurement_start_s 5 s): RMS(e_y) and max|e_y| are null"]
    assert json.loads(r.stdout.splitlines()[-1])["rms_ey_m"] is None


def test_a_config_whose_delays_are_not_whole_ticks_blames_the_key_written(tmp_path):
    """rate_hz: 333.3 used to blame pilot.tau_e_y_s with no file or line."""
    f = tmp_path / "c.yaml"
    f.write_text("timing:\n  rate_hz: 333.3\n")
    line = lrsim("headless", "--config", str(f), timeout=LIMIT_S).one_line_refusal()
    assert line == (f"lrsim headless: {f}:2: timing.rate_hz: pilot.tau_e_y_s = 0.1 s is 33.33 "
                    "ticks at timing.rate_hz 333.3 Hz; the pilot's delays must be whole ticks "
                    "(e.g. 100 or 200 Hz for the paper's 0.1 and 0.25 s)")
    f.write_text("pilot:\n  tau_e_phi_s: 0.255\n")
    line = lrsim("headless", "--config", str(f), timeout=LIMIT_S).one_line_refusal()
    assert line.startswith(f"lrsim headless: {f}:2: pilot.tau_e_phi_s: pilot.tau_e_phi_s = "
                           "0.255 s is 25.5 ticks at timing.rate_hz 100 Hz")
