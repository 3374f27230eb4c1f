# MPCC of the opponent vehicle (OV), passive policy: races its own line: no blocking term and no collision constraints (ignores the EV).
# A policy file (control/policies.py): its keys alone select the behaviour; `kmdkl-racing race --policy FILE.yaml`
# races a copy. Keys are documented in src/kmdkl_racing/control/config.py; numbers from the paper.
name: opponent_passive
role: opponent
horizon: 12
dt: 0.1
substeps: 4
speed_limit: 1.6        # m/s (the paper's OV limit)
progress_rate_max: 2.5
cost:
  contouring: 300.0
  lag: 500.0
  progress: 200.0
  force: 0.0
  steering: 1.0
  force_rate: 2.0
  steering_rate: 20.0
track_bounds:
  margin: 0.15
  slack_linear: 2000.0
  slack_quadratic: 10000.0
  hard_margin: null     # soft bounds only (the drivers the predictors were trained on)
obstacle:
  enabled: false        # ignore the EV (no collision constraints)
  k_sigma: 0.0          # the EV's plan is deterministic
  disks: 4
  max_obstacles: 3
  extra_margin: 0.02
  activation_distance: 4.0
  slack_linear: 2000.0
  slack_quadratic: 10000.0
blocking:
  weight: 0.0  # > 0 blocks, < 0 yields, 0 neither: on (e_lat - e_lat_ev)^2 / (1 + gap)^2, EV 0..range m behind
  range: 3.5            # m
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
  max_force: 0.0
# The family of drivers this policy stands for: the realistic simulation profile draws each
# number per race from its [low, high] range (control/config.py DriverVariation).
driver:
  speed_limit: [1.5, 1.7]      # m/s
  contouring: [200.0, 400.0]
  blocking_weight: [0.0, 0.0]        # neither
  blocking_range: [3.0, 4.0]     # m
  reaction_delay: [0.0, 0.15]    # s added to the age of the EV's state it acts on
