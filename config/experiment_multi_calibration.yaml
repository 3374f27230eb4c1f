# Issue 28: what the EV's online recalibration costs against several OVs. The multi-opponent study
# (config/experiment_multi.yaml, the same grids and seeds 9000 on, 30 races each) with KM-DKL as
# shipped (calibration online) beside KM-DKL without recalibration (calibration none). Chosen on 12
# tuning races of three OVs (seeds 9600-9611, not the study's): there the online scales grew to 2-11
# and the uncalibrated EV gained 2.17 positions per race against 1.25, with the same clean-finish rate.
# The shipped KM-DKL's races are those of results/multi (the same seeds and code path).
# `kmdkl-racing evaluate --config config/experiment_multi_calibration.yaml --out out/multi_calibration`;
# its report.md, results.json and protocol.json are in results/multi_calibration/.
profile: realistic
predictors:
  - kmdkl
  - {name: kmdkl, label: kmdkl-uncalibrated, options: {calibration: none}}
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
  predictors: [kmdkl, kmdkl-uncalibrated]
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
