"""The model pilots of SPEC §6-§7 against the paper's numbers and their own structure."""

from __future__ import annotations

import numpy as np
import pytest

from pilot_models.batch import metrics, simulate
from pilot_models.model_pilot import ModelPilot, NoiseStream, pack_pilot
from plant import channels as ch


def test_paper_reference_at_4_deg(cfg):
    """FB max|e_y| ~ 3.0 m, RLFF ~ 0.27 m (paper: 3.0 m and 0.26-0.28 m), no remnant."""
    fb = metrics(simulate(cfg, "FB", remnant=False), cfg)["max_ey_m"]
    rlff = metrics(simulate(cfg, "RLFF", remnant=False), cfg)["max_ey_m"]
    assert fb == pytest.approx(3.0, abs=0.05)
    assert 0.26 <= rlff <= 0.28
    assert fb / rlff > 10.0  # "one order of magnitude"


@pytest.mark.parametrize("level", [0.5, 1.0, 2.0, 4.0, 6.0])
def test_ordering_small_to_moderate_disturbance(cfg, level):
    m = {
        name: metrics(simulate(cfg, name, remnant=False, gain=level), cfg)["max_ey_m"]
        for name in ("FB", "RFF", "LFF", "RLFF")
    }
    assert m["RLFF"] < m["LFF"] < m["RFF"] < m["FB"]


def _impulse_response(cfg, model, channel, value, n=60):
    """First tick at which the pilot's u moves when one input channel steps at tick 0."""
    src = ModelPilot(cfg, model, remnant=False)
    src.reset(0)
    fr = np.zeros(ch.N_CHANNELS)
    fr[channel] = value
    out = [src.read(fr) for _ in range(n)]
    nz = np.flatnonzero(np.abs(out) > 0)
    return int(nz[0]) if nz.size else None


def test_delays_are_exact_ticks(cfg):
    # e_y: 10 ticks (tau_e_y) + 25 ticks (tau_e_phi) + 1 tick of the held-input H_nms
    assert _impulse_response(cfg, "FB", ch.E_Y, 1.0) == 36
    # phi: 25 ticks + 1
    assert _impulse_response(cfg, "FB", ch.PHI, 0.1) == 26
    # lateral feedforward via phi_t: f_t'' enters undelayed, then H_e_phi's 25 ticks
    assert _impulse_response(cfg, "LFF", ch.F_T_DDOT, 1.0) == 26
    # roll feedforward of the lateral feedforward: f_t''' -> u_c at once
    assert _impulse_response(cfg, "RLFF", ch.F_T_DDDOT, 1.0) == 1
    assert _impulse_response(cfg, "FB", ch.F_T_DDDOT, 1.0) is None


def test_neuromuscular_filter_has_unit_gain(cfg):
    """A constant roll error settles to u = K_e_phi * e_phi (H_nms(0) = 1)."""
    src = ModelPilot(cfg, "FB", remnant=False)
    src.reset(0)
    fr = np.zeros(ch.N_CHANNELS)
    fr[ch.PHI] = -0.1
    u = [src.read(fr) * cfg.stick.gain for _ in range(3000)]
    assert u[-1] == pytest.approx(cfg.pilot.K_e_phi * 0.1, rel=1e-9)


def test_remnant_variance_matches_discrete_lyapunov(cfg):
    """var(n) of H_n driven by white noise held per tick (N(0, 1) draws, scaled in the
    packed input vector) equals the closed form."""
    from scipy.linalg import solve_discrete_lyapunov

    q = pack_pilot(cfg, "FB", True)
    ad = q[15:24].reshape(3, 3)
    bd = q[24:27].reshape(3, 1)
    c = q[27]
    p = solve_discrete_lyapunov(ad, bd @ bd.T)
    expected = c * c * p[0, 0]
    src = ModelPilot(cfg, "FB", remnant=True)
    src.reset(5)
    fr = np.zeros(ch.N_CHANNELS)
    n = []
    for _ in range(120_000):
        src.read(fr)
        n.append(fr[ch.REMNANT])
    assert np.var(n[1000:]) == pytest.approx(expected, rel=0.06)


def test_remnant_share_of_u(cfg):
    """SPEC §7: the remnant is roughly 15 % of var(u) over the window (calibrated: the mean
    over the four models is held in test_remnant_calibration.py)."""
    shares = []
    for model in ("FB", "RLFF"):
        f = simulate(cfg, model, remnant=True, seed=1)[500:]
        shares.append(np.var(f[:, ch.REMNANT]) / np.var(f[:, ch.U]))
    assert all(0.05 < s < 0.2 for s in shares)


def test_noise_stream_blocks_equal_one_draw():
    a = NoiseStream(42).take(20000)
    ref = np.random.Generator(np.random.PCG64(42)).standard_normal(20000)
    np.testing.assert_array_equal(a, ref)
    s = NoiseStream(42)
    np.testing.assert_array_equal([s.next() for _ in range(7000)], ref[:7000])


def test_delay_must_be_whole_ticks(cfg):
    from app.config import ConfigError

    bad = cfg.replace(**{"pilot.tau_e_phi_s": 0.255})
    with pytest.raises(ConfigError, match="tau_e_phi_s: 0.255 s is not a whole number of ticks"):
        ModelPilot(bad)


def test_python_control_cross_check(cfg):
    """An independent FB simulation (python-control, Pade delays) agrees within 1 %."""
    import control as ct

    from app.commands.bench_core import fb_python_control
    from plant.task import disturbance, target

    t = np.arange(6000) * cfg.timing.dt
    sysc = fb_python_control(cfg, 6)
    resp = ct.forced_response(sysc, T=t, U=np.vstack([target(t, cfg)[0], disturbance(t, cfg)]))
    e_ct = np.ravel(resp.outputs)
    ours = simulate(cfg, "FB", remnant=False)[:, ch.E_Y]
    assert np.max(np.abs(e_ct[500:])) == pytest.approx(np.max(np.abs(ours[500:])), rel=0.01)
    assert np.sqrt(np.mean((e_ct - ours) ** 2)) < 0.02 * np.sqrt(np.mean(ours**2))
