"""prediction/fast.py reads GPyTorch internals: a release without them is refused with a clear error."""
from dataclasses import replace

import numpy as np
import pytest

from kmdkl_racing.prediction.dkl import GPDynamicsModel
from kmdkl_racing.prediction.fast import FastPredictive
from kmdkl_racing.prediction.kinds import KINDS
from kmdkl_racing.prediction.normalization import Normalization
from kmdkl_racing.prediction.predictor_config import training_settings
from kmdkl_racing.versions import DependencyError


def test_the_fast_predictive_refuses_a_gpytorch_without_the_internals_it_reads():
    architecture = replace(training_settings("dkl").architecture, inducing_points=8, channels=4)
    model = GPDynamicsModel(KINDS["dkl"].variant, architecture)
    del model.gp.variational_strategy.base_variational_strategy._variational_distribution  # as if renamed
    normalization = Normalization(np.zeros(10), np.ones(10), np.zeros(4), np.ones(4))
    with pytest.raises(DependencyError, match="variational-strategy internals"):
        FastPredictive(model, normalization)
