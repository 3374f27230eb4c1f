# Issue 27's OOD flag after a policy switch that meets the situation in which the two drivers differ:
# the suite's aggressive OV turns cooperative at the first moment from 5 s on that its view puts
# another car 0-4 m behind it (`cooperative@5+close`; the timed switch of experiment_ood_switch.yaml,
# at 15 s, found the EV that close again after it in only 7 of 29 races). KM-DKL as shipped (the band
# calibration, the hysteresis flag) and with `ood_alarm: conformal` (the shipped model's conformal
# threshold, set by `kmdkl-racing calibrate-ood` on trained-policy races at seeds 600000 on), 30
# races each (seeds 7000 on, the suite's), and one Table I race per policy (the format's minimum).
# `kmdkl-racing evaluate --config config/experiment_ood_close_switch.yaml --out out/ood_close_switch`;
# its report.md, results.json and protocol.json are in results/ood_close_switch/.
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
    - {policy: aggressive, switch: [cooperative@5+close], label: aggressive_to_cooperative_when_close}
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
