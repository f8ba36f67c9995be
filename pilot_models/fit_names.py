"""The pilot-model fit's names and choices, with no imports: ``lrsim``'s parser (``app/commands/
fit.py``) reads them while it is built, for every call, ``--help`` included, so they must not
pull in numba or numpy (``pilot_models.fit`` and ``fit_kernels`` import them from here)."""

#: The fitted parameters, named as in the config's ``pilot`` section (and its sets).
NAMES = (
    "K_e_phi", "tau_e_phi_s", "K_e_y", "T_e_y_s", "tau_e_y_s",
    "omega_nms", "zeta_nms", "K_t_y", "K_t_phi",
)
#: The two delays: whole ticks, searched on a grid, not fitted continuously.
DELAYS = ("tau_e_y_s", "tau_e_phi_s")
#: The fit criteria (``pilot_models.fit``'s docstring) and the default.
METHODS = ("pem", "closed", "open")
DEFAULT_METHOD = "pem"
