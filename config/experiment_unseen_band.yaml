# Issue 27's band calibration at full size (realistic profile, 30 races per opponent and
# predictor): KM-DKL as shipped, KM-DKL with `calibration_band: [0.0, 2.0]` (the passing band's own
# scales, fitted by `kmdkl-racing calibrate-band` on 40 closed-loop races of the trained policies at
# seeds 610000-610039, and recalibrated online apart from the other predictions) and DKL, against the
# suite's four opponents (seeds 7000 on, held out: nothing is fitted on them); KM-DKL with and
# without the band on the Table I grids (seeds 1000 on), so that "nothing gets worse against the
# trained policies" is a paired comparison on the same races; and both on the unseen study's
# cooperative races (the realistic protocol's seeds: the tuning set the default is chosen on, apart
# from the suite's).
# `kmdkl-racing evaluate --config config/experiment_unseen_band.yaml --out out/unseen_band`; its
# report.md, results.json and protocol.json are in results/unseen_band/.
profile: realistic
predictors:               # kmdkl: one calibration group, the default when this ran (commit 8236704 + 1f1e485)
  - {name: kmdkl, options: {calibration_band: null}}
  - {name: kmdkl, label: kmdkl-band, options: {calibration_band: [0.0, 2.0]}}
policies: [passive, aggressive]
races_per_policy: 30
laps: 3
seed: 1000
scoring:
  start_s: 1.0
  proximity: [0.0, 2.0]
unseen:                   # the tuning set: the protocol's unseen-study races (its seeds, not the suite's)
  policy: cooperative
  predictors: [kmdkl, kmdkl-band]
  races: 10
  laps: 3
suite:
  opponents:
    - cooperative
    - fast
    - late_blocker
    - {policy: aggressive, switch: [cooperative@15], label: aggressive_to_cooperative}
  predictors: [kmdkl, kmdkl-band, dkl]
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
