"""The typed sections of config/predictor.yaml: what predictors run with and how models train.

`predictor_config` reads the file into these with `config_files.dataclass_from_dict(...,
required=True)`, so the YAML is the one source of every value here: no field has a default.
The architectures are also what a model.json stores to rebuild a network (`storage.py`).
Kept free of torch, like `kinds.py`, which names each kind's settings class.
"""
from dataclasses import dataclass
from typing import Optional, Tuple


@dataclass(frozen=True)
class PredictorOptions:
    """`common` merged with `predictors.<name>`: what every predictor is built with."""

    horizon: int          # N, prediction steps
    dt: float             # s, one prediction step
    fixed_sigma: float    # m, the circle of the deterministic predictors (CAV, NMPC(GT))
    samples: int          # Q, Monte-Carlo samples of the sampling predictors
    sample_noise: bool    # Algorithm 1 samples y = f + noise (false: the latent f only)
    seed: int             # seed of the predictor's random draws
    calibration: str      # "online", "offline" or "none" (`calibration.py`)
    calibration_step_size: float              # gamma of the online update of log(scale)
    calibration_bounds: Tuple[float, float]   # [low, high] of the covariance scale, times the offline one
    calibration_local_window: float           # s of short-step scores the local inflation looks at (0: off)
    calibration_local_steps: int              # the first steps whose scores drive the local inflation
    ood_window: float                         # s of matured scores the OOD score looks at
    ood_thresholds: Tuple[float, float]       # [raise, clear] of the OOD flag
    ood_alarm: str                            # "hysteresis" (ood_thresholds) or "conformal" (the model's threshold)
    calibration_band: Optional[Tuple[float, float]]  # m, [low, high] of s_ov - s_ev recalibrated apart; null: one group
    calibration_band_step_size: Optional[float]      # gamma of the band group's update; null: calibration_step_size
    adaptation: str                           # "none", "scale" or "last_layer": in-race adaptation (`adaptation.py`)
    adaptation_prior: float                   # prior standard deviation of the correction's weights
    adaptation_memory: float                  # s, time constant of its forgetting towards the prior
    adaptation_inflation_count: float         # pseudo-observations at variance scale 1 it starts from
    adaptation_band: Optional[Tuple[float, float]]  # m, [low, high] of s_ov - s_ev with a scale of its own; null: one

    def adaptation_settings(self) -> "AdaptationSettings":
        """The `adaptation_*` options as the adapter takes them."""
        return AdaptationSettings(self.adaptation_prior, self.adaptation_memory, self.adaptation_inflation_count,
                                  self.adaptation_band, ADAPTATION_RESTART_AFTER)


ADAPTATION_MODES = ("none", "scale", "last_layer")  # predictor option `adaptation`
ADAPTATION_RESTART_AFTER = 0.5  # s: a clock jump back this far restarts it, as the history buffer (`online.py`)


@dataclass(frozen=True)
class AdaptationSettings:
    """The predictor options `adaptation*` (config/predictor.yaml)."""

    prior: float            # prior standard deviation of the correction's weights (normalised output units)
    memory: float           # s, time constant of the forgetting towards the prior
    inflation_count: float  # pseudo-observations at kappa = 1 the variance scale starts from
    band: Optional[Tuple[float, float]]  # m, the gap s_ov - s_ev with a variance scale of its own (None: one scale)
    restart_after: float    # s, a history stamp this far before the newest one restarts it

    def problems(self):
        found = []
        if not self.prior > 0.0:
            found.append("adaptation_prior must be > 0, got %r" % self.prior)
        if not self.memory > 0.0:
            found.append("adaptation_memory must be > 0 s, got %r" % self.memory)
        if not self.inflation_count > 0.0:
            found.append("adaptation_inflation_count must be > 0, got %r" % self.inflation_count)
        if self.band is not None and not (len(self.band) == 2 and self.band[0] < self.band[1]):
            found.append("adaptation_band must be [low, high] with low < high, got %r" % (self.band,))
        return found


@dataclass(frozen=True)
class LearnedOptions(PredictorOptions):
    """The options of a learned predictor: also the directory of its trained model."""

    model_dir: str


@dataclass(frozen=True)
class TrainingSettings:
    """`training.common` merged with `training.<kind>`: what every kind's training reads."""

    seed: int                           # seed of the split, the initialisation and the mini-batches
    split_by: str                       # "race" or "window" (`training_data.split_indices`)
    split: Tuple[float, float, float]   # train, validation, test fractions
    max_epochs: int                     # epochs at most
    patience: int                       # epochs without a better validation NLL before stopping
    max_minutes: float                  # wall-clock cap of the epoch loop
    evaluation_windows: int             # test windows rolled out over the full horizon
    calibration_windows: int            # validation windows of the offline calibration
    threads: int                        # torch threads while training
    batch_size: int                     # D, windows per mini-batch


@dataclass(frozen=True)
class GPArchitecture:
    """Encoder and variational GP of the one-step models (KM-DKL, DKL, GPR)."""

    history: int                  # M, steps of the input window
    channels: int                 # width of the encoder's per-step block
    latent_dim: int               # L
    kernel_sizes: Tuple[int, ...]  # of the causal convolutions, whose outputs are averaged
    inducing_points: int          # learned inducing points of the variational GP, per output
    nu: float                     # Matern smoothness of the GP and of k_phi, k_y
    jitter: float                 # added to K_ZZ
    output_lengthscale_bounds: Optional[Tuple[float, float]]   # k_y's lengthscale interval; null: unbounded
    spectral_coefficient: Optional[float]   # c of the distance-aware encoder (`encoder.py`); null: plain


# architecture keys added after models were written, with the value that builds those models as they were
GP_ARCHITECTURE_ADDED = {"spectral_coefficient": None}


@dataclass(frozen=True)
class LearningRates:
    """Adam's learning rate per parameter group of a GP model."""

    encoder: float                # the encoder's weights (with encoder_weight_decay)
    gp: float                     # the GP's mean and kernel hyperparameters
    variational: float            # the variational distribution and the inducing points
    likelihood: float             # the Gaussian likelihood's noise
    metric: float                 # KM-DKL's metric kernels k_phi and k_y of L_dist


@dataclass(frozen=True)
class MetricLossWeights:
    """Weights of KM-DKL's L_dist and L_sense (paper eqs. 3 and 4)."""

    w1: float       # weight of the latent spread's excess in L_sense: max(0, w1 (sigma - alpha))
    alpha: float    # the latent standard deviation above which L_sense penalises it
    w2: float       # weight of L_dist in the training loss L_mll + w2 L_dist + w3 L_sense
    w3: float       # weight of L_sense


@dataclass(frozen=True)
class GPTrainingSettings(TrainingSettings):
    architecture: GPArchitecture
    learning_rates: LearningRates
    encoder_weight_decay: float   # Adam's weight decay on the encoder's weights
    losses: MetricLossWeights     # KM-DKL's metric losses (DKL and GPR train without them)


@dataclass(frozen=True)
class DNNArchitecture:
    """The MultiPath++-style DNN baseline."""

    history: int    # M, steps of the input window
    hidden: int     # width of the LSTM history encoder, the current-step encoder and the head
    horizon: int    # steps it predicts (at least the prediction horizon)


@dataclass(frozen=True)
class DNNTrainingSettings(TrainingSettings):
    architecture: DNNArchitecture
    learning_rate: float   # Adam's
    weight_decay: float    # Adam's weight decay
