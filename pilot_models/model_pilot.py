"""The paper's pilot model (Figs. 3-5, Eqs. 3-9, Table 1) with remnant (Eq. 20) as an input
source: it reads a frame and hands the loop a stick deflection, like a joystick does.

    phi_t = K_t_y f_t''/9.81 + [K_e_y (T_e_y e_y' + e_y)](t - tau_e_y)
    u_c   = K_t_phi phi_t'/1.2 + K_e_phi [phi_t - phi](t - tau_e_phi)
    u     = H_nms u_c + H_n w

The feedforward uses the target's analytic derivatives (the target is memorised). H_t_phi
acts on all of phi_t, so it needs the derivative of the delayed lateral feedback,
K_e_y (T_e_y e_y'' + e_y') with e_y' = f_t' - y' and e_y'' = f_t'' - y''. Delays are whole
ticks (ring buffers); H_nms and H_n are discretised exactly for an input held over a tick,
their output at t_k being the filter state at t_k. The remnant's white noise has the spectral
density ``remnant.intensity``: each tick's draw has variance intensity / dt
(``pilot_models.remnant``).
"""

from __future__ import annotations

import numpy as np

from pilot_models.config import PilotConfig
from pilot_models.remnant import noise_std
from plant import channels as ch
from plant.errors import ConfigError
from plant.jit import njit
from plant.lti import remnant_filter, second_order, zoh

# Packed pilot vector layout.
_KTY, _KTPHI, _KEY, _TEY, _KEPHI, _NEY, _NEPHI, _GAIN, _REM = range(9)
_NMS_A = 9  # 4 values, row-major
_NMS_B = 13  # 2 values
_REM_A = 15  # 9 values
_REM_B = 24  # 3 values
_REM_C = 27  # 1 value (K_n w^3)
_Q_LEN = 28
Q_REMNANT = _REM  # index of the remnant on/off flag


def delay_ticks(tau_s: float, rate_hz: float, key: str) -> int:
    """A delay as whole ticks; anything else is a configuration error (SPEC §6)."""
    n = tau_s * rate_hz
    k = int(round(n))
    if abs(n - k) > 1e-9:
        raise ConfigError(
            f"{key}: {tau_s} s is not a whole number of ticks at {rate_hz:g} Hz"
        )
    return k


def pack_pilot(
    cfg: PilotConfig, model: str | None = None, remnant: bool | None = None
) -> np.ndarray:
    """Every parameter of the pilot model as one float64 vector for the kernels."""
    pc = cfg.pilot
    name = pc.model if model is None else model
    if name not in pc.sets:
        raise ConfigError(f"pilot model {name!r} is not one of {', '.join(pc.sets)}")
    ff = pc.sets[name]
    rate = cfg.timing.rate_hz
    dt = cfg.timing.dt
    q = np.zeros(_Q_LEN)
    q[_KTY] = ff.K_t_y / pc.K_c_y_inverse
    q[_KTPHI] = ff.K_t_phi / pc.K_c_phi_inverse
    q[_KEY] = pc.K_e_y
    q[_TEY] = pc.T_e_y_s
    q[_KEPHI] = pc.K_e_phi
    q[_NEY] = delay_ticks(pc.tau_e_y_s, rate, "pilot.tau_e_y_s")
    q[_NEPHI] = delay_ticks(pc.tau_e_phi_s, rate, "pilot.tau_e_phi_s")
    q[_GAIN] = cfg.stick.gain
    rem = cfg.remnant.enabled if remnant is None else remnant
    q[_REM] = 1.0 if rem and cfg.remnant.K_n > 0.0 else 0.0
    a, b, _ = second_order(pc.omega_nms, pc.zeta_nms)
    ad, bd = zoh(a, b, dt)
    q[_NMS_A : _NMS_A + 4] = ad.ravel()
    q[_NMS_B : _NMS_B + 2] = bd.ravel()
    r = cfg.remnant
    a, b, c = remnant_filter(r.K_n, r.omega_n, r.zeta_n)
    ad, bd = zoh(a, b, dt)
    q[_REM_A : _REM_A + 9] = ad.ravel()
    # the per-tick draw is N(0, 1); its std for the configured spectral density goes into B
    q[_REM_B : _REM_B + 3] = bd.ravel() * noise_std(r.intensity, dt)
    q[_REM_C] = c[0, 0]
    return q


@njit(inline="always")
def state_size(q: np.ndarray) -> int:
    """Length of the pilot's state vector (tick count, delay rings, filter states)."""
    return 1 + 2 * (int(q[_NEY]) + 1) + (int(q[_NEPHI]) + 1) + 2 + 3


@njit(inline="always")
def pilot_read_impl(fr: np.ndarray, s: np.ndarray, q: np.ndarray, w: float) -> float:
    """One tick of the pilot: reads frame ``fr``, updates state ``s``, writes the remnant
    channel, returns the stick deflection (rad) for the wanted u (the loop clamps it)."""
    k = int(s[0])
    ney = int(q[_NEY])
    nephi = int(q[_NEPHI])
    ly = ney + 1
    lphi = nephi + 1
    o_a = 1
    o_ad = o_a + ly
    o_e = o_ad + ly
    o_x = o_e + lphi
    o_n = o_x + 2

    e_y = fr[ch.E_Y]
    e_y_dot = fr[ch.F_T_DOT] - fr[ch.Y_DOT]
    e_y_ddot = fr[ch.F_T_DDOT] - fr[ch.Y_DDOT]
    k_ey = q[_KEY]
    t_ey = q[_TEY]
    # lateral error feedback H_e_y and its derivative, delayed by n_ey ticks
    wi = k % ly
    ri = (k + 1) % ly
    s[o_a + wi] = k_ey * (t_ey * e_y_dot + e_y)
    s[o_ad + wi] = k_ey * (t_ey * e_y_ddot + e_y_dot)
    a_del = s[o_a + ri]
    ad_del = s[o_ad + ri]
    phi_t = q[_KTY] * fr[ch.F_T_DDOT] + a_del
    phi_t_dot = q[_KTY] * fr[ch.F_T_DDDOT] + ad_del
    # roll error feedback H_e_phi, delayed by n_ephi ticks
    wi = k % lphi
    ri = (k + 1) % lphi
    s[o_e + wi] = phi_t - fr[ch.PHI]
    e_phi_del = s[o_e + ri]
    u_c = q[_KTPHI] * phi_t_dot + q[_KEPHI] * e_phi_del
    # neuromuscular filter: output at t_k, then advance with u_c held
    x0 = s[o_x]
    x1 = s[o_x + 1]
    u = x0
    s[o_x] = q[_NMS_A] * x0 + q[_NMS_A + 1] * x1 + q[_NMS_B] * u_c
    s[o_x + 1] = q[_NMS_A + 2] * x0 + q[_NMS_A + 3] * x1 + q[_NMS_B + 1] * u_c
    # remnant: H_n driven by white noise held over the tick
    n = 0.0
    if q[_REM] != 0.0:
        z0 = s[o_n]
        z1 = s[o_n + 1]
        z2 = s[o_n + 2]
        n = q[_REM_C] * z0
        ra = _REM_A
        s[o_n] = q[ra] * z0 + q[ra + 1] * z1 + q[ra + 2] * z2 + q[_REM_B] * w
        s[o_n + 1] = q[ra + 3] * z0 + q[ra + 4] * z1 + q[ra + 5] * z2 + q[_REM_B + 1] * w
        s[o_n + 2] = q[ra + 6] * z0 + q[ra + 7] * z1 + q[ra + 8] * z2 + q[_REM_B + 2] * w
    fr[ch.REMNANT] = n
    s[0] = k + 1
    return (u + n) / q[_GAIN]


class NoiseStream:
    """The remnant's white noise: PCG64 seeded by the run's seed, drawn in blocks (the same
    numbers as one long draw, so the loop and the batch kernel agree)."""

    BLOCK = 6000

    def __init__(self, seed: int) -> None:
        self._rng = np.random.Generator(np.random.PCG64(seed))
        self._buf = self._rng.standard_normal(self.BLOCK)
        self._i = 0

    def take(self, n: int) -> np.ndarray:
        out = np.empty(n)
        j = 0
        while j < n:
            if self._i == self._buf.size:
                self._buf = self._rng.standard_normal(self.BLOCK)
                self._i = 0
            m = min(n - j, self._buf.size - self._i)
            out[j : j + m] = self._buf[self._i : self._i + m]
            self._i += m
            j += m
        return out

    def next(self) -> float:
        if self._i == self._buf.size:
            self._buf = self._rng.standard_normal(self.BLOCK)
            self._i = 0
        v = self._buf[self._i]
        self._i += 1
        return v


class ModelPilot:
    """Input source: the paper's model pilot (FB, RFF, LFF or RLFF), with or without remnant."""

    kind = "model"
    channels: tuple[str, ...] = ("remnant",)
    within_travel = False  # the wanted deflection may pass the stop: the plant clamps it

    def __init__(self, cfg: PilotConfig, model: str | None = None, remnant: bool | None = None):
        self.model = cfg.pilot.model if model is None else model
        self.params = pack_pilot(cfg, self.model, remnant)
        self.remnant = bool(self.params[_REM])
        self._state = np.zeros(state_size(self.params))
        self._noise = NoiseStream(0)
        self.seed = 0

    def reset(self, seed: int) -> None:
        self.seed = int(seed)
        self._state[:] = 0.0
        self._noise = NoiseStream(self.seed)

    def read(self, frame: np.ndarray) -> float:
        w = self._noise.next() if self.remnant else 0.0
        return pilot_read_impl(frame, self._state, self.params, w)

    def warm_up(self, frame: np.ndarray) -> None:
        """Load the compiled pilot (numba's cache) before the clock starts, on a scratch
        state and frame: it leaves no trace in the source."""
        pilot_read_impl(frame.copy(), np.zeros_like(self._state), self.params, 0.0)

    def close(self) -> None:
        pass

    def describe(self) -> dict:
        return {"input": "model", "pilot": self.model, "remnant": self.remnant, "seed": self.seed}
