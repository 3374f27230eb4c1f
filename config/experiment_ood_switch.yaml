# Issue 27's OOD flag after a policy switch with the conformal alarm: KM-DKL with `ood_alarm:
# conformal` (raised while the OOD score is above the shipped model's conformal threshold, set by
# `kmdkl-racing calibrate-ood` on trained-policy races at seeds 600000 on) beside the default
# hysteresis flag, 30 races each against the suite's aggressive OV that turns cooperative at 15 s
# (seeds 7000 on, the suite's), and one Table I race per policy (the format's minimum).
# `kmdkl-racing evaluate --config config/experiment_ood_switch.yaml --out out/ood_switch`; its
# report.md, results.json and protocol.json are in results/ood_switch/.
profile: realistic
predictors:
  - kmdkl
  - {name: kmdkl, label: kmdkl-conformal, options: {ood_alarm: conformal}}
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
suite:
  opponents:
    - {policy: aggressive, switch: [cooperative@15], label: aggressive_to_cooperative}
  predictors: [kmdkl, kmdkl-conformal]
  races: 30
  laps: 3
  seed: 7000
multi:                    # not run here (races: 0)
  grids:
    - {opponents: [aggressive, passive], label: aggressive+passive}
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
