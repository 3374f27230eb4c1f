# MPCC of the ego vehicle (EV): the paper's eq. (1) with uncertainty-inflated ellipse
# constraints around the predicted OV. Keys are documented in
# src/kmdkl_racing/control/config.py; numbers from the paper where it gives them.
name: ego
role: ego
horizon: 12             # N
dt: 0.1                 # Ts, s
substeps: 4             # RK4 substeps per step: h = 0.025 s, stable down to ~0.4 m/s (yaw eigenvalue ~ -90/s)
speed_limit: 1.9        # m/s, bound on v_lon (the paper's EV limit)
progress_rate_max: 2.5  # m/s, bound on the progress rate v_t (above the speed limit so it never binds first)
cost:
  contouring: 5.0       # Qc
  lag: 500.0            # Ql
  progress: 200.0       # Q_theta (q_s), per metre of progress over the horizon
  force: 0.0            # R_u on F_xx^2, N^-2
  steering: 1.0         # R_u on delta^2, rad^-2
  force_rate: 2.0       # R_d on (F_k - F_{k-1})^2, N^-2
  steering_rate: 20.0   # R_delta on (delta_k - delta_{k-1})^2, rad^-2
track_bounds:
  margin: 0.15          # m kept between the CG and the edge: half the car's diagonal footprint
  slack_linear: 2000.0
  slack_quadratic: 10000.0
  hard_margin: 0.05     # m the planned CG always keeps from the edge (hard; the ellipse gives way first)
obstacle:
  enabled: true
  k_sigma: 2.0          # standard deviations of the predicted OV position added to the ellipse
  disks: 4              # the EV as four disks along its heading
  extra_margin: 0.02    # m added to the nominal semi-axes
  activation_distance: 4.0  # m, constraints only where the OV is this close to the plan
  slack_linear: 2000.0
  slack_quadratic: 10000.0
blocking:
  weight: 0.0           # the EV does not block
  range: 3.5
solver:
  backend: sqp          # real-time iteration over HPIPM (bench/mpcc.py); ipopt (the reference) or fatrop
  compile: true
  compiler: gcc
  compiler_flags: [-O1]
  max_iter: 2           # SQP iterations per solve: 1 = real-time iteration (Ipopt: 40; a solve without
                        # multipliers, first of a race or after a fallback, takes 5)
  max_wall_time: 0.040  # s, time cap per solve (Ipopt; the SQP checks it between iterations)
  objective_scale: 0.01 # on every weight inside the NLP (keeps the objective O(10))
  tol: 1.0e-3           # Ipopt's tolerance; the SQP stops at a step this small
  acceptable_tol: 0.1   # acceptable_*, warm_start_*: Ipopt only
  acceptable_iter: 1
  constraint_tolerance: 1.0e-3  # m, rad, m/s of dynamics violation a plan may have
  warm_start_push: 1.0e-2
  warm_start_mu: null
  force_failure: false
fallback:
  max_force: 0.0        # N: coast on the previous plan's steering
driver: null            # the EV's numbers are never drawn
