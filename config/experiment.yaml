# The paper's experiment (Sec. V) in simulation: `kmdkl-racing evaluate --config config/experiment.yaml`.
# Race i of every predictor and policy uses seed `seed + i`, so all predictors meet the same
# starting grids (and, in the realistic profile, the same drawn plants and drivers). Races use
# config/sim.yaml for everything not set here. Every key is required. A policy is a shipped name
# (config/mpcc_opponent_<name>.yaml) or a policy file's path. A predictor entry is a registry
# name (nmpc, cav, dnn, gpr, dkl, kmdkl) or a mapping {name: NAME, label: LABEL, options: {...}}:
# `options` change the predictor's options of config/predictor.yaml for this entry only (passed
# to the race as RaceConfig.predictor_options), `label` names the entry in every table, race
# directory and comparison (it defaults to the name), so variants of one predictor can stand
# side by side, e.g. {name: kmdkl, label: kmdkl-f, options: {sample_noise: false}}, or an uncalibrated
# variant {name: kmdkl, label: kmdkl-uncal, options: {calibration: none}}; `ood_reaction`
# ({k_sigma, speed_limit, near}) sets the EV's reaction to the OOD flag in that entry's races
# (RaceConfig.ood_reaction; none by default), e.g. config/experiment_ood.yaml.
profile: realistic        # simulation profile of every race (config/sim.yaml profiles; --profile ideal)
predictors: [nmpc, cav, dnn, gpr, dkl, kmdkl]   # Table I, in the paper's column order
policies: [passive, aggressive]                  # the trained policies
races_per_policy: 30      # per predictor and policy (--races N); 30 + 30 races per Table I column
laps: 3                   # a race ends after the EV's 3 laps or a major collision
seed: 1000
scoring:
  # One window for every predictor: a prediction is scored when it was made at t >= start_s
  # (s since the race start) and its whole horizon lies inside the race, whatever the
  # predictor (history-based or not) needed before. 1.0 s = M x dt = 10 x 0.1 s, the first
  # moment at which every learned predictor has its full history in both profiles.
  start_s: 1.0
  proximity: [0.0, 2.0]   # m, prediction errors count while proximity[0] <= s_ov - s_ev <= proximity[1]
unseen:                   # the unseen-policy study (Fig. 7): NLL and coverage, headline in the band
  policy: cooperative
  predictors: [dkl, kmdkl, gpr, dnn]   # entries as in `predictors` (a label of one of them reuses it)
  races: 30
  laps: 3
suite:                    # the unseen-opponent suite: opponents no model was trained on, in closed loop. Held
                          # out: no model, scale or threshold is fitted on these races (the tuning set of the
                          # unseen-opponents work is the `cooperative` dataset of config/datasets.yaml); races: 0 leaves it out
  opponents:              # a policy, or {policy, switch: [POLICY@SECONDS[+close], ...], label}: the OV changes policy
                          # mid-race (+close: at the first moment from SECONDS on with a car 0-4 m behind it)
    - cooperative         # yields (the unseen policy)
    - fast                # the blocker, faster than every trained driver
    - late_blocker        # blocks later and harder than every trained driver
    - {policy: aggressive, switch: [cooperative@15], label: aggressive_to_cooperative}
  predictors: [kmdkl, dkl]   # entries as in `predictors` (a label of one of them reuses it)
  races: 30               # per opponent and predictor
  laps: 3
  seed: 7000              # grids seed + i (away from Table I's, the held-out logs' and the datasets' seeds)
multi:                    # more than one opponent (issue 28): every entry races every grid, race i from seed + i;
                          # races: 0 leaves it out
  grids:                  # the OVs' policies in grid order (cars ov, ov2, ov3; the EV starts behind them all);
                          # a list, or {opponents: [...], label} (label default: the policies joined by +)
    - {opponents: [aggressive, passive], label: aggressive+passive}
    - {opponents: [aggressive, passive, cooperative], label: aggressive+passive+cooperative}
  predictors: [kmdkl, cav, nmpc]   # entries as in `predictors` (a label of one of them reuses it)
  races: 30               # per grid and predictor (the issue's target: 30)
  laps: 3
  seed: 9000              # grids seed + i (away from Table I's, the suite's, the held-out logs' and the datasets' seeds)
open_loop:                # every predictor replayed on the same recorded races (the accuracy table)
  reference: nmpc         # the EV of the common logs (a label of `predictors`): follows close and overtakes
  table_races: true       # the reference's Table I races are common logs
  policies: [passive, aggressive, cooperative]  # held-out races of the reference EV against these
  races: 10               # held-out races per policy
  laps: 2
  seed: 5000              # held-out grids: seed + i (away from the Table I and dataset seeds)
  # Entries replayed on the common logs only (no races of their own): every probabilistic
  # predictor uncalibrated beside its (online-calibrated) Table I entry, and KM-DKL with more
  # Monte-Carlo samples (Q) than the default 25, for the coverage and cost of Q.
  variants:
    - {name: kmdkl, label: kmdkl-uncal, options: {calibration: none}}
    - {name: dkl, label: dkl-uncal, options: {calibration: none}}
    - {name: gpr, label: gpr-uncal, options: {calibration: none}}
    - {name: dnn, label: dnn-uncal, options: {calibration: none}}
    - {name: kmdkl, label: kmdkl-q50, options: {samples: 50}}
    - {name: kmdkl, label: kmdkl-q100, options: {samples: 100}}
statistics:
  confidence: 0.95        # of every interval
  resamples: 2000         # bootstrap resamples (percentile intervals, races resampled within each policy)
  seed: 0                 # of the bootstrap
  compare: kmdkl          # paired comparisons: this entry against every other one, on the same seeds
snapshots: 4              # race snapshots with predicted ellipses in the report (Fig. 6)
workers: 0                # worker processes (0: one per core)
quick:                    # --quick: a smoke-test profile
  races_per_policy: 1
  laps: 1
  unseen_races: 1
  open_loop_races: 1
