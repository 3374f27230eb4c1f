# Opponent (OV) trajectory predictors. Read by `prediction.predictor_config` into the typed
# settings of `prediction/settings.py`: every key below is required (the code holds no
# defaults), and an unknown key or a wrong type is refused with this file and the key named.
#
# `common` + `predictors.<name>`: the options (`PredictorOptions`; a learned kind also needs
# its `model_dir`, relative to this config/ directory) that
# `registry.create_predictor(name, track, options)` starts from; options passed in code win.
#
# `training.common` + `training.<kind>`: the settings of `kmdkl-racing train --model <kind>`
# (the class the kind names in `prediction/kinds.py`). DKL is KM-DKL without L_dist and
# L_sense, with the same settings.

common:
  horizon: 12            # N, prediction steps
  dt: 0.1                # s, one prediction step (= the models' history step)
  fixed_sigma: 0.1       # m, standard deviation of the circle given to CAV and NMPC(GT)
  samples: 25            # Q, Monte-Carlo samples of the sampling predictors
  sample_noise: true     # Algorithm 1 samples y = f + noise (false: the latent f only)
  seed: 0                # seed of the predictors' random draws
  # Recalibration of the predicted covariances (prediction/calibration.py): online (adaptive
  # conformal inference from the model's offline scales), offline (the scales fitted on the
  # validation split, fixed), none (the predictor's own covariances, no scoring)
  calibration: online
  calibration_step_size: 0.05      # gamma: change of log(scale) per matured prediction and unit miss
  calibration_bounds: [0.25, 25.0] # the covariance scale stays within these times the offline one
                                   # (the ellipse's axes within x0.5 .. x5 of the offline ones)
  calibration_local_window: 0.0    # s: > 0 multiplies every step's scale by the recent short-step
                                   # scores' median over their validation median, when above 1 (0: off)
  calibration_local_steps: 6       # the first steps whose scores drive that local inflation
  ood_window: 1.0        # s of matured scores the out-of-distribution score looks at
  ood_thresholds: [0.5, 0.25]      # the OOD flag is raised at this score and cleared at this one
  ood_alarm: hysteresis  # the OOD flag: hysteresis (ood_thresholds) or conformal (raised while the score is
                         # above the model's conformal threshold, kmdkl-racing calibrate-ood: false alarms
                         # on races like its calibration races at most its alpha)
  calibration_band: null # m, [low, high] of s_ov - s_ev: predictions made with the OV that far ahead (the
                         # passing band, [0.0, 2.0]) are recalibrated apart, from the model's band
                         # calibration (kmdkl-racing calibrate-band, fitted on closed-loop races of the
                         # trained policies); null: one group for all
  calibration_band_step_size: null # gamma of the band group's online update (its predictions mature after the
                                   # passing episode is over, so it may need to move faster); null: calibration_step_size
  # In-race adaptation of the one-step GP models (prediction/adaptation.py) from the OV's matured
  # one-step deltas during the race (restarted per race and on a clock jump back): scale learns a
  # variance scale per output (and per context, adaptation_band); last_layer also a Bayesian linear
  # correction of the one-step mean on [latent, 1]; none: off
  adaptation: none
  adaptation_prior: 0.3            # prior standard deviation of the correction's weights (normalised units)
  adaptation_memory: 10.0          # s, time constant of the forgetting towards the prior
  adaptation_inflation_count: 20.0 # pseudo-observations at variance scale 1 the scale starts from
  adaptation_band: [0.0, 2.0]      # m: predictions made with 0 <= s_ov - s_ev <= 2 (the passing band) have
                                   # a variance scale of their own; null: one scale for all

predictors:
  cav: {calibration: none}    # the paper's fixed circle (calibration: online recalibrates it too)
  nmpc: {calibration: none}
  gpr: {model_dir: models/gpr}
  dkl: {model_dir: models/dkl}
  kmdkl: {model_dir: models/kmdkl, calibration_band: [0.0, 2.0], calibration_band_step_size: 0.2}   # results/unseen_band(_step)
  dnn: {model_dir: models/dnn}

training:
  common:
    seed: 0
    split_by: race         # race: whole races go to one split (pooled over the datasets and
                           # policies, no labels); window: independent windows (overlapping
                           # windows of one race then land in train and test alike)
    split: [0.7, 0.15, 0.15]   # train, validation, test fractions
    max_epochs: 150        # KM-DKL: ~2.5 s per epoch on the default datasets on an idle 2-core machine
    patience: 20           # epochs without a better validation NLL before stopping
    max_minutes: 8.5       # wall-clock cap of the epoch loop (keeps a KM-DKL run under 10 min
                           # on a busy machine; a run it cuts short says so: stopped_by)
    evaluation_windows: 300    # test windows rolled out over the full horizon for the metrics
    calibration_windows: 1000  # validation windows scored for the offline calibration (model.json)
    threads: 1             # torch threads: with more, a busy shared machine makes them spin-wait

  kmdkl: &gp_model
    batch_size: 512        # D, the mini-batch of L_mll and L_dist
    architecture:
      history: 10          # M
      channels: 50         # width of the per-step block
      latent_dim: 11       # L
      kernel_sizes: [3, 5, 7, 9]
      inducing_points: 200
      nu: 1.5              # Matern smoothness of the GP and of k_phi, k_y (0.5, 1.5 or 2.5)
      jitter: 1.0e-4       # added to K_ZZ; fixed so float32 and float64 agree
      output_lengthscale_bounds: [0.01, 1.0]   # k_y's lengthscale interval (normalised y);
                           # unbounded, L_dist is minimised by l_y, l_phi -> infinity
      spectral_coefficient: null   # c of the distance-aware encoder (spectral normalisation + orthogonal
                                   # residual, prediction/encoder.py); null: the plain encoder
    learning_rates: {encoder: 0.003, gp: 0.01, variational: 0.01, likelihood: 0.01, metric: 0.01}
    encoder_weight_decay: 1.0e-4
    losses:
      w1: 2.0              # eq. (3) weight of the latent spread term
      alpha: 3.0           # eq. (3) threshold of the latent standard deviation
      w2: 1.0              # eq. (4) weight of L_dist
      w3: 0.05             # eq. (4) weight of L_sense

  dkl: *gp_model

  gpr: *gp_model          # the encoder settings do not apply: GPR sees the current z_k only

  dnn:
    batch_size: 256
    architecture:
      history: 10
      hidden: 64
      horizon: 12
    learning_rate: 0.001
    weight_decay: 1.0e-5
