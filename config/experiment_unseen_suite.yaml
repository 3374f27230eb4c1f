# Issue 27's unseen-opponent suite at full size (30 races per opponent and predictor, realistic
# profile): KM-DKL as shipped, KM-DKL with `adaptation: scale` (the variance scales learnt from the
# OV's matured one-step deltas: the variant tools/ablate_unseen.py chose on the realistic protocol's
# logged races, results/unseen_ablation/open_loop.md, before these races) and DKL, against the
# suite's four opponents (seeds 7000 on, held out: nothing is fitted on them), and KM-DKL with and
# without the adaptation on the Table I grids (seeds 1000 on) against the trained policies, so that
# "nothing gets worse against the trained policies" is a paired comparison on the same races.
# `kmdkl-racing evaluate --config config/experiment_unseen_suite.yaml --out out/unseen_suite` (every
# key as in config/experiment.yaml); its report.md, results.json and protocol.json are in
# results/unseen_suite/.
profile: realistic
predictors:
  - kmdkl
  - {name: kmdkl, label: kmdkl-scale, options: {adaptation: scale, adaptation_band: null}}
policies: [passive, aggressive]
races_per_policy: 30
laps: 3
seed: 1000
scoring:
  start_s: 1.0
  proximity: [0.0, 2.0]
unseen:                   # the suite's cooperative cell stands for it here
  policy: cooperative
  predictors: [kmdkl]
  races: 0
  laps: 3
suite:
  opponents:
    - cooperative
    - fast
    - late_blocker
    - {policy: aggressive, switch: [cooperative@15], label: aggressive_to_cooperative}
  predictors: [kmdkl, kmdkl-scale, dkl]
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
