# 100 races per arm against the aggressive OV (issue 17's closed-loop condition; the shipped MPCC)
# kmdkl-racing evaluate --config results/calibration/aggressive_100/experiment.yaml --out DIR   (commit 29bc52f)
profile: realistic
predictors:
  - kmdkl
  - {name: kmdkl, label: kmdkl-uncal, options: {calibration: none}}
policies: [aggressive]
races_per_policy: 100
laps: 3
seed: 1000
scoring:
  start_s: 1.0
  proximity: [0.0, 2.0]
unseen:
  policy: cooperative
  predictors: []
  races: 0
  laps: 3
open_loop:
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
