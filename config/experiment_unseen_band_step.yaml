# Issue 27's band step size in closed loop (realistic profile, 30 races per opponent and predictor):
# KM-DKL as shipped (the band calibration, its group updated at calibration_step_size 0.05) beside the
# same with `calibration_band_step_size: 0.2` (the band group's online update four times as fast: its
# predictions mature 1.2 s after they are made, when a passing episode is mostly over). 0.2 is the knee
# of an offline replay of the online update on the tuning set's logs (the unseen study's 10 cooperative
# races at the protocol's seeds, results/unseen_band's run: in-band step-12 2-sigma 0.50 at 0.05, 0.63
# at 0.2, 0.65 at 0.4). Rule, written before this run: ship it if on the tuning set the in-band
# 2-sigma coverage is higher and on the 60 Table I grids nothing is worse beyond its paired interval
# (overtaking, majors, closed-loop MSE; coverage within +-5 points of nominal). The suite (seeds 7000 on)
# is held out: it says what the choice gives, it does not make it.
# `kmdkl-racing evaluate --config config/experiment_unseen_band_step.yaml --out out/unseen_band_step`;
# its report.md, results.json and protocol.json are in results/unseen_band_step/.
profile: realistic
predictors:               # kmdkl: as shipped (the band, its step size calibration_step_size)
  - kmdkl
  - {name: kmdkl, label: kmdkl-band-fast, options: {calibration_band_step_size: 0.2}}
policies: [passive, aggressive]
races_per_policy: 30
laps: 3
seed: 1000
scoring:
  start_s: 1.0
  proximity: [0.0, 2.0]
unseen:                   # the tuning set: the protocol's unseen-study races (its seeds, not the suite's)
  policy: cooperative
  predictors: [kmdkl, kmdkl-band-fast]
  races: 10
  laps: 3
suite:
  opponents:
    - cooperative
    - fast
    - late_blocker
    - {policy: aggressive, switch: [cooperative@15], label: aggressive_to_cooperative}
  predictors: [kmdkl, kmdkl-band-fast]
  races: 30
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
