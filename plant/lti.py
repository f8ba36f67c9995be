"""Small LTI helpers: exact zero-order-hold discretisation without importing scipy at
start-up (a headless run stays fast to start)."""

from __future__ import annotations

import numpy as np


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (fine for the small,
    well-scaled matrices here; a test holds it against scipy.linalg.expm)."""
    a = np.asarray(a, dtype=np.float64)
    norm = np.linalg.norm(a, 1)
    s = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    x = a / (2.0**s)
    n = a.shape[0]
    result = np.eye(n)
    term = np.eye(n)
    for j in range(1, 30):
        term = term @ x / j
        result = result + term
        if np.max(np.abs(term)) < 1e-18 * max(1.0, np.max(np.abs(result))):
            break
    for _ in range(s):
        result = result @ result
    return result


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of x' = A x + B u with u held over dt: exp([[A, B], [0, 0]] dt)."""
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    b = np.asarray(b, dtype=np.float64).reshape(a.shape[0], -1)
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    e = expm(big * dt)
    return e[:n, :n].copy(), e[:n, n:].copy()


def second_order(omega: float, zeta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of omega^2 / (s^2 + 2 zeta omega s + omega^2); state [x, x']."""
    a = np.array([[0.0, 1.0], [-omega * omega, -2.0 * zeta * omega]])
    b = np.array([[0.0], [omega * omega]])
    c = np.array([[1.0, 0.0]])
    return a, b, c


def remnant_filter(K_n: float, omega_n: float, zeta_n: float):
    """(A, B, C) of Eq. 20: K_n w^3 / ((s^2 + 2 zeta w s + w^2)(s + w)), controllable form."""
    w = omega_n
    a2 = 2.0 * zeta_n * w + w
    a1 = w * w + 2.0 * zeta_n * w * w
    a0 = w**3
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-a0, -a1, -a2]])
    b = np.array([[0.0], [0.0], [1.0]])
    c = np.array([[K_n * w**3, 0.0, 0.0]])
    return a, b, c
