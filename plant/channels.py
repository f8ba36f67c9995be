"""The frame: one float64 vector per tick, the same layout in the loop, the kernels and files.

Frame k holds the state at t_k (SPEC §4 tick order) and the stick and u given at t_k.
Indices are module constants so numba compiles them in.
"""

from __future__ import annotations

CHANNELS: tuple[tuple[str, str, str], ...] = (
    ("t", "s", "simulation time k*dt"),
    ("wall", "s", "monotonic time at the tick's start, since the run's start"),
    ("stick", "rad", "stick deflection after the clamp"),
    ("u", "rad", "control input u = gain * stick"),
    ("phi", "rad", "total roll angle, disturbance included"),
    ("phi_u", "rad", "roll angle due to u alone"),
    ("y", "m", "lateral position"),
    ("y_dot", "m/s", "lateral velocity"),
    ("y_ddot", "m/s^2", "lateral acceleration K_c_y * phi"),
    ("f_t", "m", "lateral target"),
    ("f_t_dot", "m/s", "target velocity"),
    ("f_t_ddot", "m/s^2", "target acceleration"),
    ("f_t_dddot", "m/s^3", "target jerk"),
    ("e_y", "m", "lateral error f_t - y"),
    ("f_d", "rad", "roll disturbance f_dphi"),
    ("remnant", "rad", "model pilot remnant added to u (0 for other inputs)"),
)

NAMES: tuple[str, ...] = tuple(c[0] for c in CHANNELS)
UNITS: dict[str, str] = {c[0]: c[1] for c in CHANNELS}
INDEX: dict[str, int] = {n: i for i, n in enumerate(NAMES)}
N_CHANNELS = len(CHANNELS)

T = 0
WALL = 1
STICK = 2
U = 3
PHI = 4
PHI_U = 5
Y = 6
Y_DOT = 7
Y_DDOT = 8
F_T = 9
F_T_DOT = 10
F_T_DDOT = 11
F_T_DDDOT = 12
E_Y = 13
F_D = 14
REMNANT = 15

#: Channels every run file has (a source may add its own, e.g. ``remnant``).
BASE_CHANNELS: tuple[str, ...] = NAMES[:REMNANT]

assert NAMES[REMNANT] == "remnant" and N_CHANNELS == 16
