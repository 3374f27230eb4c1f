# The EV's reaction to the out-of-distribution flag (issue 17: "default chosen by the
# experiment"): KM-DKL (online recalibration) with no reaction, with k = 3 standard deviations
# around the OV while the flag is up, and with a 1.2 m/s speed limit near the OV while it is up,
# on the Table I and unseen seeds. `kmdkl-racing evaluate --config config/experiment_ood.yaml
# --out results/ood` (every key as in config/experiment.yaml; an entry's `ood_reaction` is
# RaceConfig.ood_reaction: k_sigma, speed_limit, near).
profile: realistic
predictors:
  - kmdkl
  - {name: kmdkl, label: kmdkl-ood-k3, ood_reaction: {k_sigma: 3.0}}
  - {name: kmdkl, label: kmdkl-ood-slow, ood_reaction: {speed_limit: 1.2}}
policies: [passive, aggressive]
races_per_policy: 30
laps: 3
seed: 1000
scoring:
  start_s: 1.0
  proximity: [0.0, 2.0]
unseen:
  policy: cooperative
  predictors: [kmdkl, kmdkl-ood-k3, kmdkl-ood-slow]
  races: 30
  laps: 3
suite:                    # not run here (races: 0; the key is required)
  opponents: [cooperative]
  predictors: [kmdkl]
  races: 0
  laps: 3
  seed: 7000
multi:                    # not run here (races: 0; the key is required)
  grids: [[aggressive, passive]]
  predictors: [kmdkl]
  races: 0
  laps: 3
  seed: 9000
open_loop:                # not the point here: one held-out log (the key is required)
  reference: kmdkl
  table_races: false
  policies: [aggressive]
  races: 1
  laps: 1
  seed: 5000
  variants: []
statistics:
  confidence: 0.95
  resamples: 2000
  seed: 0
  compare: kmdkl
snapshots: 0
workers: 0
quick:
  races_per_policy: 1
  laps: 1
  unseen_races: 1
  open_loop_races: 1
