# lrsim default configuration: every number of the experiment (../shared/SPEC.md).
# A user file given with --config overrides any part of it; unknown keys are errors.

timing:
  rate_hz: 100.0          # tick rate of the loop (SPEC §1)
  duration_s: 60.0        # one run
  measurement_start_s: 5.0  # run-in 0-5 s, measurement window [5 s, end)
  block_s: 0.5            # frames reach bulk listeners (the recorder) in blocks this long

target:                   # SPEC §2: 7th-order smooth steps
  distance_m: 121.92      # D = 400 ft
  reposition_s: 15.0      # T
  onsets_s: [10.0, 35.0]
  directions: [1.0, -1.0] # +1 to the right, -1 back
  countdown_s: 5.0        # countdown visible during [onset - 5 s, onset)

disturbance:              # SPEC §3, Eq. 21, Table 2
  gain: 4.0               # K_dphi: the paper's "standard deviation in degrees" (true std 0.9986 * gain)
  period_s: 55.0          # T_m
  harmonics: [3, 5, 7, 11, 17, 23, 31, 41, 53, 71, 87]
  amplitudes: [0.7, 0.7, 0.7, 0.7, 0.07, 0.07, 0.07, 0.07, 0.07, 0.07, 0.07]
  phases_rad: [3.0164, 3.6567, 1.6974, 4.8099, 4.9964, 1.1742, 3.0773, 2.7997, 4.0609, 4.4571, 4.7418]

helicopter:               # SPEC §4, Eqs. 1-2
  K_c_phi: 1.2
  K_c_y: 9.81

stick:                    # SPEC §5
  gain: 3.0               # u = gain * deflection (rad)
  max_deflection_deg: 17.0

pilot:                    # SPEC §6, Table 1 (the model pilot of headless runs)
  model: RLFF             # one of the names under sets
  K_e_phi: 2.5
  tau_e_phi_s: 0.25
  K_e_y: 0.15
  T_e_y_s: 1.0
  tau_e_y_s: 0.1
  omega_nms: 12.0         # rad/s
  zeta_nms: 0.2
  K_c_phi_inverse: 1.2    # the pilot's inverse model of Eq. 7 (H_tphi = K_tphi s / 1.2)
  K_c_y_inverse: 9.81     # and of Eq. 9 (H_ty = K_ty s^2 / 9.81)
  sets:
    FB: {K_t_y: 0.0, K_t_phi: 0.0}
    RFF: {K_t_y: 0.0, K_t_phi: 1.0}
    LFF: {K_t_y: 1.0, K_t_phi: 0.0}
    RLFF: {K_t_y: 1.0, K_t_phi: 1.0}

remnant:                  # SPEC §7, Eq. 20
  enabled: true
  K_n: 0.2
  omega_n: 12.7           # rad/s
  zeta_n: 0.26

input:                    # lab inputs (joystick, keyboard, mouse)
  joystick: 0
  axis: 0
  invert: false
  dead_zone: 0.0          # fraction of full axis travel
  keyboard_rate_per_s: 2.0  # axis units per second while an arrow key is held

display:                  # SPEC §11
  scene: outside          # outside (Fig. 11) or schematic (Fig. 2)
  width: 1280
  height: 720
  fullscreen: false
  display_index: 0
  eye_height_ft: 35.0
  field_of_view_deg: 60.0
  score_seconds: 3.0      # how long the score screen stays after a run

motion:                   # SPEC §10
  roll_gain: 0.5
  lateral_gain: 0.06
  lateral_center_m: 60.96 # D / 2: the course is centred on the linear axis
