# ego's own MPCC (started from config/mpcc_ego.yaml): edit it for this car; config/mpcc_ego.yaml stays the
# default of the headless simulator.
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
  max_obstacles: 3      # K: the most other cars (the nearest) whose ellipses a solve avoids
  extra_margin: 0.02    # m added to the nominal semi-axes
  activation_distance: 4.0  # m, constraints only where the OV is this close to the plan
  slack_linear: 2000.0
  slack_quadratic: 10000.0
blocking:
  weight: 0.0           # the EV does not block
  range: 3.5
solver:
  backend: sqp          # real-time iteration over HPIPM (bench/mpcc.py); ipopt (the reference) or fatrop:
                        # each with its own limits below (MPCCConfig.with_backend switches both)
  limits:               # per back end, per solve: iterations and wall time (s)
    sqp: {max_iter: 2, max_wall_time: 0.040}     # SQP iterations: 1 = real-time iteration; a solve without
                        # multipliers (first of a race, after a fallback) takes 5; time checked between iterations
    ipopt: {max_iter: 40, max_wall_time: 0.040}  # warm started, Ipopt meets its tolerances (tol, acceptable_*
                        # below) in 4 iterations at the median, 9 at p90, 30 at p99 (the EV in 6 realistic races;
                        # 0.8 % reach 40); at ~1 ms + 1 ms per iteration (README) 40 iterations and 40 ms bind
                        # together, leaving 10 ms of the 20 Hz loop's 50 ms period to the rest of the tick
    fatrop: {max_iter: 40, max_wall_time: null}  # CasADi's fatrop takes no time cap; with 40 iterations its
                        # solves took 22.5 ms at most (README's candidates table)
  compile: true
  compiler: gcc
  compiler_flags: [-O1]
  objective_scale: 0.01 # on every weight inside the NLP (keeps the objective O(10))
  tol: 1.0e-3           # Ipopt's tolerance; the SQP stops at a step this small
  acceptable_tol: 0.1   # acceptable_*, warm_start_*: Ipopt only
  acceptable_iter: 1
  constraint_tolerance: 1.0e-3  # m, rad, m/s: Ipopt's constraint violation tolerance, and how far a used answer
                        # may violate its dynamics, initial state and input, progress-rate and slack bounds
  acceptance:           # ... and these two, which the SQP's re-simulated states can (control/config.py):
    speed_limit: 0.02   # m/s above the limit: the 1-sigma speed error of the estimate in realistic races
    track: 0.005        # m beyond the hard track line: the estimate's 1-sigma lateral error
  warm_start_push: 1.0e-2
  warm_start_mu: null
  force_failure: false
fallback:
  max_force: 0.0        # N: coast on the previous plan's steering
driver: null            # the EV's numbers are never drawn
