# The in-race adaptation against today's KM-DKL in closed loop (issue 27's ablation, reduced to
# what two cores shared with other jobs run in half an hour: the cooperative OV and the switch): KM-DKL as shipped and with `adaptation: scale` (the
# variance scales learnt from the OV's matured one-step deltas, one scale for all contexts), on
# the trained policies (Table I seeds) and on the unseen-opponent suite (its seeds, 7000 on).
# `kmdkl-racing evaluate --config config/experiment_unseen_ablation.yaml --out out/unseen_ablation` (every key
# as in config/experiment.yaml; its report.md, results.json and protocol.json are in results/unseen_ablation/closed_loop/). The variant was chosen before these races, by the
# open-loop replay of tools/ablate_unseen.py on the realistic protocol's logged races
# (results/unseen_ablation/open_loop.md); nothing is fitted on these races.
profile: realistic
predictors:
  - kmdkl
  - {name: kmdkl, label: kmdkl-scale, options: {adaptation: scale, adaptation_band: null}}
policies: [passive, aggressive]
races_per_policy: 4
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
    - {policy: aggressive, switch: [cooperative@15], label: aggressive_to_cooperative}
  predictors: [kmdkl, kmdkl-scale]
  races: 8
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
