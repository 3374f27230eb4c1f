# Issue 28's multi-opponent study with KM-DKL as 0.7.0 ships it (the band calibration with its own step
# size, calibration_band_step_size 0.2) beside 0.6.0's band (the common step size, the second entry of
# results/multi_band/): 30 grids each of 1 EV + 2 OVs (aggressive, passive) and 1 EV + 3 OVs
# (aggressive, passive, cooperative), seeds 9000 on as results/multi/ and results/multi_band/.
# `kmdkl-racing evaluate --config config/experiment_multi_step.yaml --out out/multi_step`; its
# report.md, results.json and protocol.json are in results/multi_step/.
profile: realistic
predictors:               # kmdkl: as shipped (0.7.0)
  - kmdkl
  - {name: kmdkl, label: kmdkl-band-0.6, options: {calibration_band_step_size: null}}
policies: [passive, aggressive]
races_per_policy: 1
laps: 3
seed: 1000
scoring:
  start_s: 1.0
  proximity: [0.0, 2.0]
unseen:                   # not run here (races: 0)
  policy: cooperative
  predictors: [kmdkl]
  races: 0
  laps: 3
suite:                    # not run here (races: 0)
  opponents: [cooperative]
  predictors: [kmdkl]
  races: 0
  laps: 3
  seed: 7000
multi:
  grids:
    - {opponents: [aggressive, passive], label: aggressive+passive}
    - {opponents: [aggressive, passive, cooperative], label: aggressive+passive+cooperative}
  predictors: [kmdkl, kmdkl-band-0.6]
  races: 30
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
