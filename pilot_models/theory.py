"""Frequency responses: of an identified ARX model, and of the paper's pilot model (Eqs. 17, 19).

Identified (discrete, z = e^(j w dt), delays included):
    Y_ft = z^-nk_ft B_ft(z^-1) / A(z^-1),   Y_ey = z^-nk_ey B_ey(z^-1) / A(z^-1)
Theory (continuous, s = j w; H_phi = H_y = 0 as in the model pilot):
    Y_ft+ey = (H_tphi + H_ephi)(H_ty + H_ey) H_nms                          (Eq. 19)
    Y_ft    = ((H_tphi + H_ephi) H_ty - H_ephi C_y^-1) H_nms                 (Eq. 17)
    Y_ey    = ((H_tphi + H_ephi) H_ey + H_ephi C_y^-1) H_nms
with H_tphi = K_tphi s / K_c_phi_inverse, H_ephi = K_ephi e^(-tau_ephi s),
H_ty = K_ty s^2 / K_c_y_inverse, H_ey = K_ey (T_ey s + 1) e^(-tau_ey s),
H_nms = w_nms^2 / (s^2 + 2 zeta w_nms s + w_nms^2) and C_y^-1 = s^2 / K_c_y (the helicopter's
phi -> y, Eq. 15).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pilot_models.arx import ArxModel
from pilot_models.config import PilotConfig
from plant.errors import ConfigError


@dataclass(frozen=True)
class PilotParameters:
    """The numbers of Table 1 that shape Y_ft+ey; ``replace`` gives fitted or what-if values."""

    K_t_y: float
    K_t_phi: float
    K_e_phi: float = 2.5
    tau_e_phi_s: float = 0.25
    K_e_y: float = 0.15
    T_e_y_s: float = 1.0
    tau_e_y_s: float = 0.1
    omega_nms: float = 12.0
    zeta_nms: float = 0.2
    K_c_phi_inverse: float = 1.2
    K_c_y_inverse: float = 9.81
    K_c_y: float = 9.81

    @classmethod
    def from_config(cls, cfg: PilotConfig, model: str | None = None) -> PilotParameters:
        """The parameters of set ``model`` (FB, RFF, LFF, RLFF or any name in pilot.sets)."""
        pc = cfg.pilot
        name = pc.model if model is None else model
        if name not in pc.sets:
            raise ConfigError(f"pilot model {name!r} is not one of {', '.join(pc.sets)}")
        ff = pc.sets[name]
        return cls(
            K_t_y=ff.K_t_y,
            K_t_phi=ff.K_t_phi,
            K_e_phi=pc.K_e_phi,
            tau_e_phi_s=pc.tau_e_phi_s,
            K_e_y=pc.K_e_y,
            T_e_y_s=pc.T_e_y_s,
            tau_e_y_s=pc.tau_e_y_s,
            omega_nms=pc.omega_nms,
            zeta_nms=pc.zeta_nms,
            K_c_phi_inverse=pc.K_c_phi_inverse,
            K_c_y_inverse=pc.K_c_y_inverse,
            K_c_y=cfg.helicopter.K_c_y,
        )

    def replace(self, **changes: float) -> PilotParameters:
        return dataclasses.replace(self, **changes)


def _elements(w: np.ndarray, p: PilotParameters) -> dict[str, np.ndarray]:
    s = 1j * np.asarray(w, dtype=np.float64)
    return {
        "H_t_phi": p.K_t_phi * s / p.K_c_phi_inverse,
        "H_e_phi": p.K_e_phi * np.exp(-p.tau_e_phi_s * s),
        "H_t_y": p.K_t_y * s * s / p.K_c_y_inverse,
        "H_e_y": p.K_e_y * (p.T_e_y_s * s + 1.0) * np.exp(-p.tau_e_y_s * s),
        "H_nms": p.omega_nms**2 / (s * s + 2.0 * p.zeta_nms * p.omega_nms * s + p.omega_nms**2),
        "C_y_inv": s * s / p.K_c_y,
    }


def theory_ft_ey(w: np.ndarray, p: PilotParameters) -> np.ndarray:
    """Eq. 19: Y_ft+ey(j w) = (H_tphi + H_ephi)(H_ty + H_ey) H_nms."""
    h = _elements(w, p)
    return (h["H_t_phi"] + h["H_e_phi"]) * (h["H_t_y"] + h["H_e_y"]) * h["H_nms"]


def theory_parts(w: np.ndarray, p: PilotParameters) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 17 with H_phi = H_y = 0: (Y_ft, Y_ey); their sum is Eq. 19."""
    h = _elements(w, p)
    roll = h["H_t_phi"] + h["H_e_phi"]
    y_ft = (roll * h["H_t_y"] - h["H_e_phi"] * h["C_y_inv"]) * h["H_nms"]
    y_ey = (roll * h["H_e_y"] + h["H_e_phi"] * h["C_y_inv"]) * h["H_nms"]
    return y_ft, y_ey


def theory_for(cfg: PilotConfig, w: np.ndarray, model: str) -> np.ndarray:
    """Eq. 19 for a named parameter set of the config."""
    return theory_ft_ey(w, PilotParameters.from_config(cfg, model))


def closed_loop_poles(cfg: PilotConfig, model: str | None = None) -> np.ndarray:
    """The poles (z, at the tick rate) of the model pilot's closed loop with the helicopter,
    exactly as the loop flies it: Fig. 3 with Eq. 17's elements, the delays as whole ticks,
    H_nms and the plant discretised for a held u (model_pilot.py, plant/helicopter.py). The
    target, disturbance and remnant only drive the loop; the stick's clamp is left out (it
    cannot make an unstable loop stable: it only bounds how fast it diverges).

    State: plant (phi_u, y, y'), H_nms (x, x'), then the delay lines of K_e_y (T_e_y e_y' +
    e_y), of its derivative and of phi_t - phi (newest first)."""
    from pilot_models.model_pilot import delay_ticks
    from plant.lti import second_order, zoh

    p = PilotParameters.from_config(cfg, model)
    rate = cfg.timing.rate_hz
    dt = cfg.timing.dt
    ney = delay_ticks(p.tau_e_y_s, rate, "pilot.tau_e_y_s")
    nephi = delay_ticks(p.tau_e_phi_s, rate, "pilot.tau_e_phi_s")
    kcphi, kcy = cfg.helicopter.K_c_phi, cfg.helicopter.K_c_y
    i_p, i_x, i_a = 0, 3, 5
    i_ad = i_a + ney
    i_e = i_ad + ney
    n = i_e + nephi
    eye = np.eye(n)
    phi_u, y, v = eye[i_p], eye[i_p + 1], eye[i_p + 2]
    a = p.K_e_y * (p.T_e_y_s * -v - y)  # e_y = -y, e_y' = -y' with f_t = 0
    ad = p.K_e_y * (p.T_e_y_s * -kcy * phi_u - v)  # e_y'' = -K_c_y phi
    a_del = eye[i_a + ney - 1] if ney else a
    ad_del = eye[i_ad + ney - 1] if ney else ad
    e = a_del - phi_u  # phi_t - phi
    e_del = eye[i_e + nephi - 1] if nephi else e
    u_c = p.K_t_phi / p.K_c_phi_inverse * ad_del + p.K_e_phi * e_del
    u = eye[i_x]  # H_nms's output at t_k, then it advances with u_c held
    m = np.zeros((n, n))
    an, bn = zoh(*second_order(p.omega_nms, p.zeta_nms)[:2], dt)
    m[i_x : i_x + 2] = an @ eye[i_x : i_x + 2] + np.outer(bn[:, 0], u_c)
    ap = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [kcy, 0.0, 0.0]])
    pd, pb = zoh(ap, np.array([[kcphi], [0.0], [0.0]]), dt)
    m[i_p : i_p + 3] = pd @ eye[i_p : i_p + 3] + np.outer(pb[:, 0], u)
    for start, length, newest in ((i_a, ney, a), (i_ad, ney, ad), (i_e, nephi, e)):
        if length:
            m[start] = newest
            m[start + 1 : start + length] = eye[start : start + length - 1]
    if not np.all(np.isfinite(m)):
        return np.array([np.inf + 0j])
    if n <= 100:  # 100 Hz: 50 states, a millisecond
        return np.linalg.eigvals(m)
    from pilot_models.blas import one_blas_thread

    with one_blas_thread():  # 1 kHz: 455 states; OpenBLAS's threads made it 4.5 s, not 0.5
        return np.linalg.eigvals(m)


def unstable_pole(cfg: PilotConfig, model: str | None = None) -> complex | None:
    """The closed loop's pole farthest outside the unit circle, or None when it is stable
    (every |z| < 1: a pole on the circle, an integrator left free, counts as unstable)."""
    z = closed_loop_poles(cfg, model)
    worst = z[np.argmax(np.abs(z))]
    return complex(worst) if abs(worst) >= 1.0 - 1e-12 else None


def _poly_z(coef: np.ndarray, zinv: np.ndarray) -> np.ndarray:
    """sum_i coef[i] z^-i at the given z^-1 values (Horner)."""
    out = np.zeros_like(zinv)
    for c in coef[::-1]:
        out = out * zinv + c
    return out


def arx_responses(
    model: ArxModel, w: np.ndarray, dt: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Y_ft, Y_ey, Y_ft+ey) of an identified model at z = e^(j w dt), delays included."""
    h = model.dt if dt is None else dt
    zinv = np.exp(-1j * np.asarray(w, dtype=np.float64) * h)
    a = _poly_z(model.a, zinv)
    y_ft = zinv**model.nk_ft * _poly_z(model.b_ft, zinv) / a
    y_ey = zinv**model.nk_ey * _poly_z(model.b_ey, zinv) / a
    return y_ft, y_ey, y_ft + y_ey


def magnitude_db(h: np.ndarray) -> np.ndarray:
    return 20.0 * np.log10(np.abs(h))


def phase_deg(h: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Unwrapped phase in degrees along the frequency axis; with ``reference``, shifted by
    whole turns so it starts within 180 deg of the reference (plots of estimate and theory
    then overlay instead of differing by 360)."""
    ph = np.degrees(np.unwrap(np.angle(h)))
    if reference is not None and ph.size:
        ref = np.degrees(np.unwrap(np.angle(reference)))
        ph = ph - 360.0 * np.round((ph[0] - ref[0]) / 360.0)
    return ph


def frequency_grid(lo: float = 0.1, hi: float = 30.0, n: int = 200) -> np.ndarray:
    """Log-spaced frequencies (rad/s) for Bode plots; the default spans Figs. 8, 9, 17, 18."""
    return np.logspace(np.log10(lo), np.log10(hi), n)


def mismatch(estimate: np.ndarray, theory: np.ndarray) -> tuple[float, float]:
    """Largest |magnitude difference| (dB) and |phase difference| (deg, wrapped to +-180)."""
    ratio = estimate / theory
    return float(np.max(np.abs(magnitude_db(ratio)))), float(
        np.max(np.abs(np.degrees(np.angle(ratio))))
    )


__all__ = [
    "PilotParameters",
    "arx_responses",
    "closed_loop_poles",
    "frequency_grid",
    "magnitude_db",
    "mismatch",
    "phase_deg",
    "theory_for",
    "theory_ft_ey",
    "theory_parts",
    "unstable_pole",
]
