"""The roll/lateral helicopter of SPEC §4 (Eqs. 1-2) and its exact zero-order-hold step.

    phi_u' = K_c_phi u,   phi = phi_u + f_dphi,   y'' = K_c_y phi

With u held over a tick, phi_u is a ramp and f_dphi a sum of sines whose first and second
integrals are known in closed form, so one step is exact up to floating point.

``Plant`` is the pure step over a frozen packed parameter vector: ``tick`` fills the stick and
u of frame k and writes frame k+1. The same ``tick_impl`` runs inside the batch kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant import channels as ch
from plant.config import PlantConfig
from plant.jit import njit
from plant.stick import StickMapping
from plant.task import (
    disturbance_at,
    disturbance_rate,
    disturbance_rate_terms,
    disturbance_step,
    pack_task,
    target_at,
)

# Packed plant vector: [0] dt [1] K_c_phi [2] K_c_y [3] stick max (rad) [4] stick gain,
# then the packed task vector (plant.task.pack_task).
_DT, _KCPHI, _KCY, _SMAX, _SGAIN, _TASK = 0, 1, 2, 3, 4, 5


def pack_plant(cfg: PlantConfig, gain: float | None = None) -> np.ndarray:
    """Everything the tick kernel needs, as one float64 vector (``gain``: K_dphi override)."""
    head = [
        cfg.timing.dt,
        cfg.helicopter.K_c_phi,
        cfg.helicopter.K_c_y,
        cfg.stick.max_deflection_rad,
        cfg.stick.gain,
    ]
    return np.concatenate([np.asarray(head, dtype=np.float64), pack_task(cfg, gain)])


@njit(inline="always")
def fill_outputs(fr: np.ndarray, p: np.ndarray, f_d: float) -> None:
    """Derived channels of a frame whose t, phi_u, y, y_dot are set (f_d: f_dphi at t)."""
    t = fr[ch.T]
    phi = fr[ch.PHI_U] + f_d
    f, fd, fdd, fddd = target_at(t, p, _TASK)
    fr[ch.F_D] = f_d
    fr[ch.PHI] = phi
    fr[ch.Y_DDOT] = p[_KCY] * phi
    fr[ch.F_T] = f
    fr[ch.F_T_DOT] = fd
    fr[ch.F_T_DDOT] = fdd
    fr[ch.F_T_DDDOT] = fddd
    fr[ch.E_Y] = f - fr[ch.Y]


@njit(inline="always")
def reset_impl(fr: np.ndarray, p: np.ndarray) -> None:
    """Frame 0: phi_u = y = y_dot = 0 at t = 0 (the disturbance acts from t = 0)."""
    fr[:] = 0.0
    fill_outputs(fr, p, disturbance_at(0.0, p, _TASK))


@njit(inline="always")
def clamp_stick(stick: float, smax: float) -> float:
    """Clamp a stick deflection to +-smax; NaN (a broken device) becomes neutral."""
    if stick != stick:
        return 0.0
    if stick > smax:
        return smax
    if stick < -smax:
        return -smax
    return stick


@njit(inline="always")
def tick_impl(k: int, cur: np.ndarray, nxt: np.ndarray, stick: float, p: np.ndarray) -> None:
    """Apply ``stick`` at tick k (fills cur's stick and u) and advance to frame k+1 (nxt)."""
    i1, i2, f_d1 = disturbance_step(k * p[_DT], p, _TASK)
    tick_core(k, cur, nxt, stick, p, i1, i2, f_d1)


@njit
def tick_rows_impl(
    k: int, cur: np.ndarray, nxt: np.ndarray, stick: float, p: np.ndarray, rows: np.ndarray
) -> None:
    """``tick_impl``, then frame k (now complete) copied into ``rows[k % len(rows)]``: the
    loop's block of recent frames, so bulk listeners (recorder, score keeper) cost nothing
    per tick in Python."""
    tick_impl(k, cur, nxt, stick, p)
    i = k % rows.shape[0]
    for j in range(cur.shape[0]):
        rows[i, j] = cur[j]


@njit(inline="always")
def disturbance_table(p: np.ndarray, n: int) -> np.ndarray:
    """The disturbance terms of ``tick_impl`` for ticks 0..n-1, as rows (I1, I2, f_d at the
    tick's end): the batch kernel reuses them across models and seeds of a sweep."""
    out = np.empty((n, 3))
    dt = p[_DT]
    for k in range(n):
        i1, i2, f_d1 = disturbance_step(k * dt, p, _TASK)
        out[k, 0] = i1
        out[k, 1] = i2
        out[k, 2] = f_d1
    return out


@njit(inline="always")
def tick_core(
    k: int,
    cur: np.ndarray,
    nxt: np.ndarray,
    stick: float,
    p: np.ndarray,
    i1: float,
    i2: float,
    f_d1: float,
) -> None:
    """The exact step given the disturbance's integrals over the tick (i1, i2) and its value
    at the tick's end (f_d1)."""
    dt = p[_DT]
    s = clamp_stick(stick, p[_SMAX])
    u = p[_SGAIN] * s
    cur[ch.STICK] = s
    cur[ch.U] = u
    kcy = p[_KCY]
    phi_u0 = cur[ch.PHI_U]
    ru = p[_KCPHI] * u  # phi_u rate over the tick
    nxt[ch.T] = (k + 1) * dt
    nxt[ch.PHI_U] = phi_u0 + ru * dt
    nxt[ch.Y_DOT] = cur[ch.Y_DOT] + kcy * (phi_u0 * dt + 0.5 * ru * dt * dt + i1)
    nxt[ch.Y] = (
        cur[ch.Y]
        + cur[ch.Y_DOT] * dt
        + kcy * (0.5 * phi_u0 * dt * dt + ru * dt * dt * dt / 6.0 + i2)
    )
    nxt[ch.WALL] = 0.0
    nxt[ch.STICK] = 0.0
    nxt[ch.U] = 0.0
    nxt[ch.REMNANT] = 0.0
    fill_outputs(nxt, p, f_d1)


@dataclass(frozen=True)
class Plant:
    """The pure helicopter step over a frozen packed parameter vector."""

    params: np.ndarray
    stick: StickMapping

    @classmethod
    def from_config(cls, cfg: PlantConfig, gain: float | None = None) -> Plant:
        p = pack_plant(cfg, gain)
        return cls(p, StickMapping.from_config(cfg))

    def initial_frame(self) -> np.ndarray:
        fr = np.zeros(ch.N_CHANNELS)
        reset_impl(fr, self.params)
        return fr

    def tick(self, k: int, cur: np.ndarray, nxt: np.ndarray, stick: float) -> None:
        tick_impl(k, cur, nxt, stick, self.params)


class Rates:
    """The rates of a frame that the frame does not hold, from the plant's own equations:
    phi' = phi_u' + f_dphi' = K_c_phi u + f_dphi'(t), with u the input applied at t_k (the
    lateral rates are in the frame: y_dot, y_ddot = K_c_y phi). The motion stream's roll-rate
    cue and a replay's re-streamed cue both come from here."""

    def __init__(self, cfg: PlantConfig) -> None:
        self.K_c_phi = cfg.helicopter.K_c_phi
        self.terms = disturbance_rate_terms(cfg)

    def phi_rate(self, frame: np.ndarray) -> float:
        return self.K_c_phi * frame[ch.U] + disturbance_rate(frame[ch.T], self.terms)
