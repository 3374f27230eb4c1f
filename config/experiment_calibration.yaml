# What calibration costs or buys in closed loop (issue 17): KM-DKL with its default online
# recalibration, uncalibrated, and online with local inflation, on the Table I seeds and against
# the unseen policy. `kmdkl-racing evaluate --config config/experiment_calibration.yaml --out
# results/calibration` (every key as in config/experiment.yaml; the paired comparisons are of
# `kmdkl` against the two others on the same seeds, plants and drivers).
profile: realistic
predictors:
  - kmdkl
  - {name: kmdkl, label: kmdkl-uncal, options: {calibration: none}}
  - {name: kmdkl, label: kmdkl-local, options: {calibration_local_window: 0.5}}
policies: [passive, aggressive]
races_per_policy: 30
laps: 3
seed: 1000
scoring:
  start_s: 1.0
  proximity: [0.0, 2.0]
unseen:
  policy: cooperative
  predictors: [kmdkl, kmdkl-uncal, kmdkl-local]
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
open_loop:                # not the point here: one held-out log per policy (the key is required)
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
