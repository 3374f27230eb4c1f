"""In-race adaptation (prediction/adaptation.py): the Bayesian last layer on the OV's matured steps."""
from dataclasses import replace

import numpy as np
import pytest
import torch

from kmdkl_racing.errors import InputError
from kmdkl_racing.prediction.adaptation import IN_BAND, OUT_OF_BAND, StepAdapter, make_adapter
from kmdkl_racing.prediction.base import InteractionHistory
from kmdkl_racing.prediction.features import FeatureSpec
from kmdkl_racing.prediction.predictor_config import predictor_options
from kmdkl_racing.prediction.rollout import SampledRolloutPredictor, constant_speed_plan
from kmdkl_racing.prediction.settings import AdaptationSettings

from test_prediction_model import NORMALIZATION, random_model

SETTINGS = AdaptationSettings(prior=0.3, memory=10.0, inflation_count=20.0, band=None, restart_after=0.5)
DT = 0.1


def last_layer(settings, dt):
    return StepAdapter(3, 2, settings, dt, correct_mean=True)


def feed(adapter, residual, steps, start=0.0, variance=0.04, seed=0, spread=0.0, context=OUT_OF_BAND):
    """`steps` observations at random latents whose delta differs from the model's mean by `residual`."""
    rng = np.random.default_rng(seed)
    for index in range(steps):
        latent = torch.from_numpy(rng.normal(size=3))
        mean = torch.zeros(2, dtype=torch.float64)
        observed = mean + torch.as_tensor(residual, dtype=torch.float64) + spread * torch.from_numpy(rng.normal(size=2))
        adapter.learn(start + DT * (index + 1), latent, mean, torch.full((2,), variance, dtype=torch.float64), observed,
                      context)


def test_before_any_step_the_model_is_unchanged():
    adapter = last_layer(SETTINGS, DT)
    latent, mean, variance = torch.randn(5, 3, dtype=torch.float64), torch.randn(5, 2), torch.rand(5, 2)
    adjusted_mean, adjusted_variance = adapter.adjust(latent, mean, variance)
    assert adjusted_mean is mean and adjusted_variance is variance


def test_a_repeated_bias_is_learnt_and_its_uncertainty_shrinks():
    adapter = last_layer(SETTINGS, DT)
    feed(adapter, [0.5, -0.2], 1)
    latent = torch.zeros(1, 3, dtype=torch.float64)
    _, variance_after_one = adapter.adjust(latent, torch.zeros(1, 2), torch.full((1, 2), 0.04))
    feed(adapter, [0.5, -0.2], 80, start=0.1)
    mean, variance = adapter.adjust(latent, torch.zeros(1, 2), torch.full((1, 2), 0.04))
    assert mean[0].numpy() == pytest.approx([0.5, -0.2], abs=0.05)
    assert (variance < variance_after_one).all()
    assert adapter.observations == 81


def test_residuals_beyond_the_models_variance_raise_the_scale_and_consistent_ones_keep_it():
    wide = last_layer(SETTINGS, DT)
    feed(wide, [0.0, 0.0], 100, spread=0.6)  # residual sd 0.6 against a predicted sd of 0.2
    consistent = last_layer(SETTINGS, DT)
    feed(consistent, [0.0, 0.0], 100, spread=0.2)
    assert (wide.kappa > 2.0).all() and (wide.kappa > 2.0 * consistent.kappa).all()
    assert (abs(consistent.kappa - 1.0) < 0.5).all()


def test_the_scale_mode_leaves_the_mean_and_scales_the_variance():
    adapter = StepAdapter(3, 2, SETTINGS, DT, correct_mean=False)
    feed(adapter, [0.3, 0.3], 100, spread=0.6)
    latent, mean, variance = torch.randn(4, 3, dtype=torch.float64), torch.randn(4, 2), torch.rand(4, 2) + 0.1
    adjusted_mean, adjusted_variance = adapter.adjust(latent, mean, variance)
    assert torch.equal(adjusted_mean, mean)
    assert torch.allclose(adjusted_variance, variance * adapter.kappa[0])
    assert (adapter.kappa > 2.0).all() and float(adapter.weights.abs().max()) == 0.0


def test_the_passing_band_has_a_scale_of_its_own():
    adapter = StepAdapter(3, 2, replace(SETTINGS, band=(0.0, 2.0)), DT, correct_mean=False)
    assert adapter.context(1.0) == IN_BAND and adapter.context(2.5) == OUT_OF_BAND and adapter.context(-0.1) == OUT_OF_BAND
    feed(adapter, [0.0, 0.0], 60, spread=0.2)                                  # outside: as the model says
    feed(adapter, [0.0, 0.0], 30, start=6.0, spread=0.8, context=IN_BAND)      # in the band: 4x its spread
    assert (adapter.kappa[IN_BAND] > 3.0 * adapter.kappa[OUT_OF_BAND]).all()
    assert (abs(adapter.kappa[OUT_OF_BAND] - 1.0) < 0.5).all()
    variance = torch.full((1, 2), 0.04, dtype=torch.float64)
    latent, mean = torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 2, dtype=torch.float64)
    assert (adapter.adjust(latent, mean, variance, IN_BAND)[1] > adapter.adjust(latent, mean, variance)[1]).all()


def test_a_policy_switch_is_followed_within_the_memory():
    adapter = last_layer(replace(SETTINGS, memory=1.0), DT)
    feed(adapter, [0.5, 0.5], 60)
    feed(adapter, [-0.5, -0.5], 40, start=6.0, seed=1)
    mean, _ = adapter.adjust(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 2), torch.full((1, 2), 0.04))
    assert (mean[0] < -0.3).all()


def test_the_same_stamp_is_not_learnt_twice_and_a_clock_jump_back_restarts():
    adapter = last_layer(SETTINGS, DT)
    feed(adapter, [0.5, 0.5], 10)
    assert adapter.observations == 10
    args = (torch.zeros(3, dtype=torch.float64), torch.zeros(2, dtype=torch.float64),
            torch.full((2,), 0.04, dtype=torch.float64), torch.ones(2, dtype=torch.float64))
    assert not adapter.learn(1.0, *args)  # the 10th step's stamp again
    assert adapter.observations == 10
    assert adapter.learn(0.2, *args)      # 0.8 s back: a new race on a restarted clock
    assert adapter.restarts == 1 and adapter.observations == 1


def test_non_finite_inputs_are_not_learnt():
    adapter = last_layer(SETTINGS, DT)
    nan = torch.tensor([float("nan"), 0.0], dtype=torch.float64)
    assert not adapter.learn(0.1, torch.zeros(3, dtype=torch.float64), torch.zeros(2, dtype=torch.float64),
                             torch.full((2,), 0.04, dtype=torch.float64), nan)
    assert adapter.observations == 0 and torch.isfinite(adapter.weights).all()


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="adaptation_prior"):
        last_layer(replace(SETTINGS, prior=0.0), DT)
    with pytest.raises(ValueError, match="adaptation_band"):
        last_layer(replace(SETTINGS, band=(2.0, 0.0)), DT)
    with pytest.raises(ValueError, match="adaptation must be one of"):
        make_adapter("online", 3, 2, SETTINGS, DT)
    assert make_adapter("none", 3, 2, SETTINGS, DT) is None
    with pytest.raises(InputError, match="adaptation must be one of"):
        predictor_options("kmdkl", overrides={"adaptation": "sometimes"})
    with pytest.raises(InputError, match="adaptation_memory"):
        predictor_options("kmdkl", overrides={"adaptation": "last_layer", "adaptation_memory": -1.0})


def biased_history(track, stamp, ov_speed, steps=11):
    """Both cars on straight lines; the OV drives at `ov_speed` (the random model predicts something else)."""
    t = DT * np.arange(steps)[::-1]
    ov = np.column_stack([track.wrap(10.0 + ov_speed * (stamp - t)), np.full(steps, 0.1), np.zeros(steps),
                          np.full(steps, ov_speed)])
    ev = np.column_stack([track.wrap(ov[:, 0] - 1.0), np.full(steps, -0.2), np.zeros(steps), np.full(steps, 1.6)])
    return InteractionHistory(stamp, ev, ov, np.zeros(6), ev_plan=constant_speed_plan(track, ev[-1], 12, DT))


@pytest.mark.parametrize("kind", ["kmdkl", "gpr"])
def test_the_rollout_learns_the_ovs_steps_from_its_histories(track, kind):
    model = random_model(kind)
    adapter = make_adapter("last_layer", model.encoder.latent_dim, 4, SETTINGS, DT)
    adapted = SampledRolloutPredictor(track, model, NORMALIZATION, FeatureSpec(), kind, adapter=adapter)
    plain = SampledRolloutPredictor(track, random_model(kind), NORMALIZATION, FeatureSpec(), kind)
    first = biased_history(track, 1.0, 1.2)
    before_reset = adapted.predict(first).frenet_mean
    adapted.predict(biased_history(track, 1.1, 1.2))
    assert adapter.observations == 2
    adapted.reset()
    assert adapter.observations == 0
    assert np.array_equal(adapted.predict(first).frenet_mean, before_reset)  # a new race starts from the prior
    adapted.reset()
    errors = {"adapted": [], "plain": []}
    for index in range(40):
        history = biased_history(track, 1.0 + DT * index, 1.2)
        truth = track.wrap(history.ov_frenet[-1, 0] + 1.2 * DT)
        for name, predictor in (("adapted", adapted), ("plain", plain)):
            step_one = predictor.predict(history).frenet_mean[0, 0]
            errors[name].append(abs(track.gap(step_one, truth)))
    assert adapter.observations == 40 and adapted.adaptation_status()["observations"] == 40
    late = slice(25, 40)
    assert np.mean(errors["adapted"][late]) < 0.5 * np.mean(errors["plain"][late])
    assert plain.adaptation_status() is None



@pytest.mark.parametrize("kind", ["kmdkl", "gpr"])
def test_the_matured_step_reused_from_the_last_rollout_is_the_one_computed_afresh(track, kind):
    """A history one step on learns from the last rollout's first step instead of computing that
    window's predictive again; computed afresh every time, adapter and predictions are the same bit
    for bit."""
    predictors = []
    for _ in range(2):
        model = random_model(kind)
        adapter = make_adapter("scale", model.encoder.latent_dim, 4, replace(SETTINGS, band=(0.0, 2.0)), DT)
        predictors.append(SampledRolloutPredictor(track, model, NORMALIZATION, FeatureSpec(), kind, adapter=adapter))
    reused, afresh = predictors
    evaluations = []
    predict = reused._engine.fast.predict
    reused._engine.fast.predict = lambda latent: evaluations.append(1) or predict(latent)
    steps = 11 + 12
    t = DT * np.arange(steps)
    ov = np.column_stack([track.wrap(10.0 + 1.2 * t), 0.1 * np.sin(t), np.zeros(steps), np.full(steps, 1.2)])
    ev = np.column_stack([track.wrap(ov[:, 0] - 1.0 - np.sin(t)), np.full(steps, -0.2), np.zeros(steps),
                          np.full(steps, 1.6)])
    for last in range(10, steps):
        history = InteractionHistory(t[last], ev[last - 10:last + 1], ov[last - 10:last + 1], np.zeros(6),
                                     ev_plan=constant_speed_plan(track, ev[last], 12, DT))
        afresh._last_window = None
        assert np.array_equal(reused.predict(history).samples, afresh.predict(history).samples)
    assert len(evaluations) == 13 + 12 * 12  # the first prediction computes its matured step, the others reuse it
    assert reused.adapter.observations == afresh.adapter.observations == 13
    assert torch.equal(reused.adapter.kappa, afresh.adapter.kappa)
