# Issue 28's multi-opponent study at full size (config/experiment.yaml `multi`, 30 races per grid
# and EV predictor, realistic profile): KM-DKL beside CAV and NMPC(GT) against two OVs (aggressive +
# passive) and three (aggressive, passive, cooperative), seeds 9000 on. The other studies are cut to
# what the file format requires (one Table I race per policy and predictor, no unseen study, no
# suite, one held-out log). `kmdkl-racing evaluate --config config/experiment_multi.yaml --out
# out/multi` (every key as in config/experiment.yaml); its report.md, results.json and protocol.json
# are in results/multi/.
profile: realistic
predictors: [kmdkl, cav, nmpc]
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
  predictors: [kmdkl, cav, nmpc]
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
