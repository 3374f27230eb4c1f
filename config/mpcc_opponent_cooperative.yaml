# MPCC of the opponent vehicle (OV), cooperative policy: yields: the aggressive cost with the blocking weight negated (the unseen policy).
# A policy file (control/policies.py): its keys alone select the behaviour; `kmdkl-racing race --policy FILE.yaml`
# races a copy. Keys are documented in src/kmdkl_racing/control/config.py; numbers from the paper.
name: opponent_cooperative
role: opponent
horizon: 12
dt: 0.1
substeps: 4
speed_limit: 1.6        # m/s (the paper's OV limit)
progress_rate_max: 2.5
cost:
  contouring: 10.0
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
  enabled: true         # avoid the EV (collision constraints)
  k_sigma: 0.0          # the EV's plan is deterministic
  disks: 4
  extra_margin: 0.02
  activation_distance: 4.0
  slack_linear: 2000.0
  slack_quadratic: 10000.0
blocking:
  weight: -500.0  # > 0 blocks, < 0 yields, 0 neither: on (e_lat - e_lat_ev)^2 / (1 + gap)^2, EV 0..range m behind
  range: 3.5            # m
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
  max_force: 0.0
# The family of drivers this policy stands for: the realistic simulation profile draws each
# number per race from its [low, high] range (control/config.py DriverVariation).
driver:
  speed_limit: [1.5, 1.7]      # m/s
  contouring: [7.0, 13.0]
  blocking_weight: [-700.0, -300.0]  # yields
  blocking_range: [3.0, 4.0]     # m
  reaction_delay: [0.0, 0.15]    # s added to the age of the EV's state it acts on
