# lrsim default configuration: every number of the experiment (../shared/SPEC.md).
# A user file given with --config overrides any part of it; unknown keys are errors.

timing:
  rate_hz: 100.0          # tick rate of the loop (SPEC §1)
  duration_s: 60.0        # one run
  measurement_start_s: 5.0  # run-in 0-5 s, measurement window [5 s, end)
  block_s: 0.5            # frames reach bulk listeners (the recorder) in blocks this long
  rt_priority: 10         # a real-time run's tick thread: SCHED_FIFO priority (1-99) and
                          # locked memory; 0: normal priority (--rt-priority overrides);
                          # also the motion start pose's stream between runs (its process)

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
  intensity: 0.02464      # rad^2 s: spectral density of the white noise w, variance per tick
                          # = intensity / dt; calibrated (lrsim calibrate remnant) so
                          # that var(n)/var(u) = 15 % on average over the four models at 4 deg

input:                    # lab inputs (joystick, keyboard, mouse)
  joystick: 0
  axis: 0
  invert: false
  dead_zone: 0.0          # fraction of full axis travel
  keyboard_rate_per_s: 2.0  # axis units per second while an arrow key is held
  axis_min: -1.0          # the joystick axis's calibration: its left stop, rest and right
  axis_centre: 0.0        # stop as read (a lab session measures them at its start and
  axis_max: 1.0           # stores them in session.yaml; each run's header has them)

display:                  # SPEC §11
  scene: outside          # outside (Fig. 11) or schematic (Fig. 2)
  width: 1280
  height: 720
  fullscreen: false
  display_index: 0
  eye_height_ft: 35.0
  field_of_view_deg: 60.0   # across the window's width
  camera_pitch_deg: 8.0     # fixed look-down of the eye, so the course fills the lower view
  score_seconds: 3.0      # how long the score screen stays after a run
  draw_every: 0           # hand every tick's frame to the display (0 or 1) or the even
                          # ticks' (2); the display, beside the loop, shows the newest
                          # frame at the rate it can
  draw_priority: 5        # while the tick has SCHED_FIFO the display's thread runs at
                          # SCHED_FIFO 5 (below it): the two share the interpreter lock, and a
                          # preempted display holding it would make ticks late; 0: normal
  vsync: false            # present on the vertical sync (monitors that tear; the flip waits)
  visual_delay_ms: 0.0    # show each frame this much later (whole ticks; the paper's ~40 ms)
  measured_latency_ms: -1.0  # stick -> light, from a photodiode (lrsim latency-test); -1: not
  measured_latency_note: ""  # measured. How and when it was (goes into every run's header)

motion:                   # SPEC §10
  roll_gain: 0.5
  lateral_gain: 0.06
  lateral_center_m: 60.96 # D / 2: the course is centred on the linear axis
  endpoint: tcp://127.0.0.1:5556  # the bridge's SUB socket; the simulator's PUB connects to it
  send_hwm: 4             # messages queued at most; more are dropped (never blocks the tick)
  connect_wait_s: 1.0     # before the first tick, wait at most this long for the bridge
  ready_timeout_s: 30.0   # before tick 0 the platform must track the run's start pose within this
  curve_secret_key: ""    # CURVE: this simulator's key pair (DIR/simulator.key_secret), "" = off
  curve_server_key: ""    # CURVE: the bridge's public key (DIR/server.key)
  status: ""              # the bridge's status stream as seen from here (its bridge.status), for
                          # a bridge on another host; "" = ask its control socket (this host)

bridge:                   # lrsim bridge: stream -> limited platform commands (docs/MOTION.md)
  endpoint: tcp://127.0.0.1:5556  # SUB socket the bridge binds
  control: tcp://127.0.0.1:5557   # REP control socket: reset, status (loopback only)
  status: ""              # PUB status stream (state at 10 Hz and at every change) for a
                          # simulator on another host, e.g. tcp://*:5558 (CURVE as endpoint)
  rate_hz: 200.0          # the bridge's own fixed-rate loop
  rt_priority: 20         # SCHED_FIFO priority of that loop (above the simulator's tick, 10:
                          # at normal priority it stalled ~120 ms beside CPU hogs); 0: normal
  engage_messages: 10     # consecutive valid "run" messages before ENGAGING
  stale_ms: 100.0         # nothing valid for this long: the stream is stale -> FADING
  max_age_ms: 50.0        # reject messages older than this (stamp_ns: simulator and bridge
                          # on ONE host; set 0 = off for a simulator on another machine)
  max_message_bytes: 512  # ZMQ_MAXMSGSIZE: a bigger message drops its connection
  max_seq_gap: 1000       # in a live stream seq rises by at most this; more is refused as junk
                          # (10 s at 100 Hz: a real-time stream that lost that many went stale)
  invalid_limit: 10       # this many rejected messages ...
  invalid_window_s: 1.0   # ... within this window -> FADING
  max_messages_per_tick: 200  # drain at most this many per tick (a flood cannot stall the loop)
  engage_velocity_fraction: 0.5  # ENGAGING moves at most at this fraction of the velocity limits
  extrapolate_ms: 20.0    # between messages, extrapolate the pose with its rate at most this long
  engaged_position_tol: 0.002  # ENGAGING -> TRACKING once within this (rad, m) ...
  engaged_velocity_tol: 0.02   # ... and this (rad/s, m/s) of the command
  parked_position_tol: 0.0005  # FADING -> PARKED once within this of neutral ...
  parked_velocity_tol: 0.005   # ... and this slow
  platform: sim           # sim (simulated servo platform), udp (datagrams), null
  udp_host: 127.0.0.1     # udp: the platform controller's address
  udp_port: 5560
  sim_omega: 40.0         # sim: servo natural frequency per axis, rad/s
  sim_zeta: 0.9           # sim: servo damping ratio
  roll:                   # roll joint nearest the cabin: cue 0.5 phi peaks near 0.3 rad
    position: 0.6         # rad (34 deg): twice the cue's peak, far inside the joint's travel
    velocity: 1.0         # rad/s: the cue's peak rate is ~0.7 rad/s (stick at its stop)
    acceleration: 4.0     # rad/s^2
    jerk: 40.0            # rad/s^3: the cue's peaks near 21 (u held over each 10 ms tick)
  lateral:                # 9.6 m linear axis: +-4.8 m of travel; the course spans +-3.66 m
    position: 4.5         # m: leaves 0.3 m of each end for the monitor and overtravel
    velocity: 1.5         # m/s: the cue's peak is 0.06 * 17.8 = 1.07 m/s
    acceleration: 2.0     # m/s^2: the cue's peak is ~0.06 * 9.81 * 0.6 = 0.35 m/s^2
    jerk: 10.0            # m/s^3: the cue's peak is ~0.4; full acceleration in 0.2 s
  # each jerk must be >= acceleration^2 / (engage_velocity_fraction * velocity)
  monitor:                # outer limits (wider): any excess latches FAULT until reset
    roll: {position: 0.7, velocity: 1.3, acceleration: 6.0, following_error: 0.15, jerk: 60.0}
    lateral: {position: 4.65, velocity: 1.8, acceleration: 2.5, following_error: 0.3,
              jerk: 15.0}
  envelope:               # plausible message values; outside them a message is junk (rejected)
    roll: 1.0             # rad
    lateral: 10.0         # m
    roll_rate: 10.0       # rad/s
    lateral_vel: 20.0     # m/s
    lateral_acc: 50.0     # m/s^2

quality:                  # a run's timing verdict: ok | degraded | invalid (sessions/quality.py)
  degraded_late_ticks: 0  # more ticks than this > 2 ms late: degraded
  degraded_max_late_ms: 2.0
  invalid_late_fraction: 0.01  # more than 1 % of the ticks late: invalid
  invalid_max_late_ms: 50.0    # one tick later than this (a visible freeze): invalid
  display_min_fps: 50.0        # a run's window presented fewer frames a second than this:
  display_fallback: degraded   # ... this verdict
  motion_lost: invalid         # --motion asked for, bridge not connected or messages dropped
