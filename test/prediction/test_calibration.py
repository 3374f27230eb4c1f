"""The online recalibrator on synthetic predictions whose true spread is known: it corrects an
overconfident predictor, leaves a calibrated one alone, tracks a sudden shift, keeps its
bounds, restarts per race and at a clock jump; the offline fit; the OOD score and its flag."""
import ast
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from kmdkl_racing.metrics import NOMINAL_COVERAGE
from kmdkl_racing.prediction.calibration import (TARGET_MISS, CalibrationSettings, OfflineCalibration,
                                                 OnlineRecalibrator, chi2_2_quantile, fit_offline, offline_scales,
                                                 raw_scores)
from kmdkl_racing.trajectory import TrajectoryDistribution

N, DT = 12, 0.1
SIGMA = 0.05  # m, the predictor's own standard deviation
SETTINGS = CalibrationSettings("online", 0.05, (0.25, 25.0), 1.0, (0.5, 0.25))


def truth(t):
    """The OV drives along x at 1.5 m/s."""
    return np.array([1.5 * t, 0.2])


class Stream:
    """Predictions every 0.1 s whose step-h mean misses the truth by N(0, (spread * SIGMA)^2 I)
    (or, with `tail_df`, by a 2-D Student t of that scale: heavier tails than the Gaussian), with
    the predictor's covariance SIGMA^2 I; the OV observed at 20 Hz."""

    def __init__(self, recalibrator, seed=0, tail_df=None):
        self.recalibrator = recalibrator
        self.rng = np.random.default_rng(seed)
        self.tail_df = tail_df
        self.t = 0.0
        self.issued = []   # (stamp, scale (N,), mean (N, 2), OOD flag, OOD score, one-sigma scale (N,))

    def error(self, spread):
        error = spread * SIGMA * self.rng.standard_normal((N, 2))
        if self.tail_df is not None:
            error /= np.sqrt(self.rng.chisquare(self.tail_df, (N, 1)) / self.tail_df)
        return error

    def run(self, predictions, spread, observe=True):
        for _ in range(predictions):
            times = self.t + DT * np.arange(1, N + 1)
            mean = np.array([truth(t) for t in times]) + self.error(spread)
            distribution = TrajectoryDistribution("synthetic", self.t, DT, np.zeros((N, 4)), np.zeros((N, 4, 4)),
                                                  mean, np.zeros(N), np.tile(SIGMA ** 2 * np.eye(2), (N, 1, 1)))
            calibrated = self.recalibrator.calibrate(distribution)
            self.issued.append((self.t, calibrated.covariance_scale.copy(), mean, calibrated.ood_flag,
                                calibrated.ood_score, calibrated.one_sigma_scales().copy()))
            for half in (0.0, 0.05):
                if observe:
                    self.recalibrator.observe(self.t + half, truth(self.t + half))
            self.t += DT
        return self

    def coverage(self, start, stop, step=N - 1):
        """Coverage of the issued step sets of predictions start..stop, scored against the truth."""
        inside = {1: [], 2: []}
        for stamp, scale, mean, _, _, one_sigma in self.issued[start:stop]:
            residual = mean[step] - truth(stamp + DT * (step + 1))
            d2 = residual @ residual / (SIGMA ** 2 * scale[step])
            inside[1].append(d2 <= one_sigma[step])
            inside[2].append(d2 <= 4.0)
        return {k: float(np.mean(v)) for k, v in inside.items()}


def assert_nominal(coverage, points):
    for k, value in coverage.items():
        assert abs(value - NOMINAL_COVERAGE[k]) <= points / 100.0, (k, coverage)


def test_a_2x_overconfident_predictor_is_within_5_points_of_nominal_after_100_predictions():
    stream = Stream(OnlineRecalibrator(SETTINGS, N)).run(1100, spread=2.0)
    for step in (0, 5, 11):
        assert_nominal(stream.coverage(100, 1100, step), 5.0)
    # the scale is about the true variance ratio, 4
    assert np.all(np.abs(np.log(stream.recalibrator.scales / 4.0)) < math.log(1.5))
    # without it the coverage is far off (0.118 and 0.393 for a 2x overconfident Gaussian)
    uncalibrated = Stream(OnlineRecalibrator(CalibrationSettings("none", 0.05, (0.25, 25.0), 1.0, (0.5, 0.25)), N))
    uncalibrated.run(300, spread=2.0)
    assert uncalibrated.coverage(0, 300)[2] < 0.5
    assert np.all(uncalibrated.recalibrator.scales == 1.0)


def test_heavy_tailed_errors_are_put_at_nominal_coverage_at_both_levels():
    """Student-t errors (3 degrees of freedom, 2x the predicted spread): no single scale of a
    Gaussian ellipse holds both levels' nominal share; the per-level scales do."""
    stream = Stream(OnlineRecalibrator(SETTINGS, N), seed=4, tail_df=3).run(1100, spread=2.0)
    for step in (0, 5, 11):
        assert_nominal(stream.coverage(100, 1100, step), 5.0)
    assert np.all(stream.recalibrator.one_sigma_scales < 1.0)   # the 1-sigma set is the tighter one


def test_the_running_coverage_the_recalibrator_reports_is_that_of_the_issued_ellipses():
    stream = Stream(OnlineRecalibrator(SETTINGS, N)).run(600, spread=2.0)
    recalibrator = stream.recalibrator
    matured = recalibrator.matured[-1]
    assert matured == 600 - N  # the last 12 predictions' step 12 lies in the future
    reported = recalibrator.coverage()
    scored = stream.coverage(0, matured)
    for k in (1, 2):
        assert reported[k][-1] == pytest.approx(scored[k])


def test_a_calibrated_predictor_is_left_alone():
    stream = Stream(OnlineRecalibrator(SETTINGS, N), seed=1).run(1000, spread=1.0)
    assert_nominal(stream.coverage(0, 1000), 5.0)
    scales = np.array([issued[1] for issued in stream.issued])
    # near 1 (gamma = 0.05: a standard deviation of ~10 % in the variance, 5 % in the axes),
    # never beyond a factor 2 in 12000 values, and 1 on average
    assert np.all(np.abs(np.log(scales)) < math.log(2.0))
    assert np.log(scales[100:]).std() < 0.15
    assert abs(np.log(scales[100:]).mean()) < math.log(1.15)


#: matured predictions per step after the spread doubles (the variance x4) within which the
#: scales' geometric mean is within a factor 1.25 of the new value and every step's within a
#: factor 2 (gamma = 0.05, from a calibrated start; measured over seeds 0-9: 79-99; 60-70 when one
#: scale served both levels, whose misses then both drove it)
SHIFT_STEPS = 100


@pytest.mark.parametrize("seed", [2, 5])
def test_a_sudden_shift_is_tracked_within_the_stated_number_of_steps(seed):
    stream = Stream(OnlineRecalibrator(SETTINGS, N), seed=seed).run(400, spread=1.0)
    assert abs(np.log(stream.recalibrator.scales).mean()) < math.log(1.25)
    stream.run(SHIFT_STEPS + N, spread=2.0)  # + N: step 12's first post-shift score comes 1.2 s later
    ratio = np.log(stream.recalibrator.scales / 4.0)
    assert abs(ratio.mean()) < math.log(1.25) and np.all(np.abs(ratio) < math.log(2.0))
    stream.run(600, spread=2.0)
    assert_nominal(stream.coverage(400 + SHIFT_STEPS + N, len(stream.issued)), 5.0)


def assert_at_bound(recalibrator, bound):
    """Both levels' scales at `bound` (times their start); a hit (miss) at the upper (lower) bound
    moves the 2-sigma scale back by gamma alpha_2 = 0.7 % (gamma (1 - alpha_2) = 4.3 %)."""
    for k, scale in recalibrator.conformal_scales().items():
        assert np.allclose(scale, bound, rtol=0.05), (k, scale)


def test_the_scale_stays_in_its_bounds_through_bursts_of_outliers_and_of_exact_predictions():
    stream = Stream(OnlineRecalibrator(SETTINGS, N)).run(300, spread=100.0)
    for k, scale in stream.recalibrator.conformal_scales().items():
        assert np.all(scale <= 25.0 + 1e-9)
    assert_at_bound(stream.recalibrator, 25.0)
    # exact predictions: the 2-sigma scale comes down by gamma alpha_2 = 0.68 % per hit, from 25 to
    # 0.25 in 680 matured predictions
    stream.run(1000, spread=0.01)
    for k, scale in stream.recalibrator.conformal_scales().items():
        assert np.all(scale >= 0.25 - 1e-12)
    assert_at_bound(stream.recalibrator, 0.25)
    # and it comes back from the bound as fast as from anywhere
    stream.run(200, spread=1.0)
    assert np.all(np.abs(np.log(stream.recalibrator.scales)) < math.log(1.6))


def test_the_bounds_are_relative_to_the_offline_scale():
    offline = OfflineCalibration(np.full(N, 40.0), np.full(N, 0.5),
                                 {level: np.full(N, 40.0 * chi2_2_quantile(level)) for level in (0.5, 0.8, 0.9, 0.95, 0.99)},
                                 100)
    stream = Stream(OnlineRecalibrator(SETTINGS, N, offline)).run(200, spread=100.0)
    assert np.allclose(stream.recalibrator.conformal_scales()[2], 40.0 * 25.0, rtol=0.05)
    assert np.allclose(stream.recalibrator.conformal_scales()[1], 20.0 * 25.0, rtol=0.05)
    stream.run(1000, spread=0.01)
    assert np.allclose(stream.recalibrator.conformal_scales()[2], 40.0 * 0.25, rtol=0.05)
    assert np.allclose(stream.recalibrator.conformal_scales()[1], 20.0 * 0.25, rtol=0.05)


def test_offline_mode_keeps_the_offline_scales_and_still_counts():
    offline = OfflineCalibration(np.full(N, 4.0), np.ones(N), {level: np.full(N, 4.0 * chi2_2_quantile(level))
                                                  for level in (0.5, 0.8, 0.9, 0.95, 0.99)}, 100)
    settings = CalibrationSettings("offline", 0.05, (0.25, 25.0), 1.0, (0.5, 0.25))
    stream = Stream(OnlineRecalibrator(settings, N, offline)).run(400, spread=2.0)
    assert np.all(stream.recalibrator.scales == 4.0)
    assert_nominal(stream.coverage(0, 400), 5.0)
    assert stream.recalibrator.matured[-1] == 400 - N
    # online starts at the offline scales: calibrated from the first prediction
    online = Stream(OnlineRecalibrator(SETTINGS, N, offline)).run(200, spread=2.0)
    assert np.allclose(online.issued[0][1], 4.0)
    assert_nominal(online.coverage(0, 200), 8.0)


def test_calibration_is_per_race_and_restarts_when_the_clock_jumps_back():
    recalibrator = OnlineRecalibrator(SETTINGS, N)
    stream = Stream(recalibrator).run(300, spread=2.0)
    assert np.all(recalibrator.scales > 2.0)
    recalibrator.reset()  # a new race (Predictor.reset)
    assert np.all(recalibrator.scales == 1.0) and recalibrator.matured.sum() == 0
    stream.run(300, spread=2.0)
    assert np.all(recalibrator.scales > 2.0)
    # a restarted simulation: the clock goes back to 0
    restarts = recalibrator.restarts
    stream.t = 0.0
    stream.run(1, spread=2.0, observe=False)
    assert recalibrator.restarts == restarts + 1
    assert np.all(stream.issued[-1][1] == 1.0) and recalibrator.matured.sum() == 0
    stream.run(300, spread=2.0)
    assert np.all(recalibrator.scales > 2.0)  # and learns again from the new clock on


def test_a_long_observation_gap_drops_the_pending_predictions_but_keeps_the_scales():
    recalibrator = OnlineRecalibrator(SETTINGS, N)
    stream = Stream(recalibrator).run(300, spread=2.0)
    scales, matured = recalibrator.scales.copy(), recalibrator.matured.copy()
    stream.run(50, spread=2.0, observe=False)  # 5 s without a word from the OV
    recalibrator.observe(stream.t, truth(stream.t))
    assert np.array_equal(recalibrator.matured, matured) and np.array_equal(recalibrator.scales, scales)
    stream.run(100, spread=2.0)
    assert np.all(recalibrator.matured > matured)


def test_steps_are_scored_at_their_time_from_interpolated_observations_only_across_short_gaps():
    recalibrator = OnlineRecalibrator(SETTINGS, N)
    mean = np.array([truth(0.1 * (h + 1)) for h in range(N)])
    distribution = TrajectoryDistribution("x", 0.0, DT, np.zeros((N, 4)), np.zeros((N, 4, 4)), mean, np.zeros(N),
                                          np.tile(SIGMA ** 2 * np.eye(2), (N, 1, 1)))
    recalibrator.calibrate(distribution)
    recalibrator.observe(0.0, truth(0.0))
    assert recalibrator.observe(0.13, truth(0.13)) == 1      # step 1 (t = 0.1) interpolated: exact
    assert recalibrator.inside[1][0] == 1
    assert recalibrator.observe(0.65, truth(0.65)) == 0     # 0.52 s gap: steps 2..6 not scored
    assert recalibrator.unscored == 5
    assert recalibrator.observe(0.75, truth(0.75)) == 1     # step 7 at 0.7 s, across 0.1 s
    assert recalibrator.observe(0.75, truth(0.75)) == 0     # a repeated stamp adds nothing


def test_non_finite_predictions_and_observations_are_not_scored():
    recalibrator = OnlineRecalibrator(SETTINGS, N)
    cov = np.tile(SIGMA ** 2 * np.eye(2), (N, 1, 1))
    cov[3] = np.nan
    bad = TrajectoryDistribution("x", 0.0, DT, np.zeros((N, 4)), np.zeros((N, 4, 4)), np.zeros((N, 2)),
                                 np.zeros(N), cov)
    recalibrator.calibrate(bad)
    assert recalibrator.observe(float("nan"), (0.0, 0.0)) == 0
    for t in np.arange(0.0, 1.5, 0.05):
        recalibrator.observe(t, (0.0, 0.0))
    assert recalibrator.matured.sum() == 0


# ---------------------------------------------------------------- offline calibration
def test_offline_fit_recovers_the_variance_ratio_and_round_trips():
    rng = np.random.default_rng(0)
    residual = 2.0 * rng.standard_normal((4000, N, 2))
    scores = (residual ** 2).sum(axis=-1)       # d2 under a unit covariance, true variance 4
    scores[:10, 0] = np.nan
    offline = fit_offline(scores)
    assert np.allclose(offline.scales, 4.0, rtol=0.08) and np.allclose(offline.one_sigma, 1.0, rtol=0.1)
    assert np.allclose(offline.threshold(0.9), 4.0 * chi2_2_quantile(0.9), rtol=0.1)
    for k in (1, 2):
        assert np.allclose(offline.coverage_scaled[k], NOMINAL_COVERAGE[k], atol=0.03)
        assert np.all(offline.coverage_raw[k] < NOMINAL_COVERAGE[k] - 0.2)
    back = OfflineCalibration.from_dict(offline.to_dict(), N)
    assert np.allclose(back.scales, offline.scales) and np.allclose(back.threshold(), offline.threshold())
    assert np.allclose(back.one_sigma, offline.one_sigma)
    assert back.source == "validation" and back.windows == 4000
    assert offline_scales([]) == (1.0, 1.0)
    with pytest.raises(ValueError, match="covariance_scale"):
        OfflineCalibration.from_dict(dict(offline.to_dict(), covariance_scale=[1.0, -1.0]), 2)
    for bad in ([1.0] * (N - 1), [5.0] * N, [0.0] * N):
        with pytest.raises(ValueError, match="one_sigma_scale"):
            OfflineCalibration.from_dict(dict(offline.to_dict(), one_sigma_scale=bad), N)


def test_an_offline_calibration_written_before_the_per_level_scales_starts_both_levels_at_its_scale(caplog):
    offline = fit_offline(4.0 * np.random.default_rng(0).chisquare(2, (500, N)))
    written_before = {key: value for key, value in offline.to_dict().items() if key != "one_sigma_scale"}
    back = OfflineCalibration.from_dict(written_before, N)
    assert np.allclose(back.scales, offline.scales) and np.all(back.one_sigma == 1.0)
    assert "kmdkl-racing calibrate" in caplog.text


def test_offline_fit_of_heavy_tailed_scores_puts_both_levels_at_nominal():
    rng = np.random.default_rng(3)
    residual = rng.standard_normal((4000, N, 2)) / np.sqrt(rng.chisquare(3, (4000, N, 1)) / 3)
    offline = fit_offline((residual ** 2).sum(axis=-1))
    # a Student t with 3 degrees of freedom: its q39 / q86 are nearer than a Gaussian's
    assert np.all(offline.one_sigma < 0.8)
    for k in (1, 2):
        assert np.allclose(offline.coverage_scaled[k], NOMINAL_COVERAGE[k], atol=0.02)
    with pytest.raises(ValueError, match="has 12 steps, the predictor predicts 13"):
        OfflineCalibration.from_dict(offline.to_dict(), 13)


def test_raw_scores_are_the_squared_mahalanobis_distances():
    cov = np.array([[[4.0, 1.0], [1.0, 2.0]]])
    residual = np.array([[0.5, -1.0]])
    expected = residual[0] @ np.linalg.solve(cov[0], residual[0])
    assert raw_scores(np.zeros((1, 2)), cov, residual)[0] == pytest.approx(expected)
    assert np.isnan(raw_scores(np.zeros((1, 2)), np.zeros((1, 2, 2)), residual)[0])


@pytest.mark.parametrize("change, message", [
    (dict(mode="sometimes"), "calibration must be one of online, offline, none"),
    (dict(step_size=0.0), "calibration_step_size must be positive"),
    (dict(scale_bounds=(1.5, 4.0)), "0 < low <= 1 <= high"),
    (dict(ood_thresholds=(0.2, 0.5)), "0 <= clear < raise <= 1"),
    (dict(ood_window=-1.0), "ood_window must be positive"),
    (dict(band=(2.0, 0.0)), "calibration_band must be"),
])
def test_bad_settings_are_refused(change, message):
    values = dict(mode="online", step_size=0.05, scale_bounds=(0.25, 25.0), ood_window=1.0, ood_thresholds=(0.5, 0.25))
    values.update(change)
    with pytest.raises(ValueError, match=message):
        OnlineRecalibrator(CalibrationSettings(**values), N)


# ---------------------------------------------------------------- out of distribution
def test_the_ood_flag_stays_down_in_distribution_and_is_raised_within_2_s_of_a_shift():
    stream = Stream(OnlineRecalibrator(SETTINGS, N), seed=3).run(1500, spread=1.0)
    assert not any(flag for _, _, _, flag, *_ in stream.issued)
    assert max(score for _, _, _, _, score, _ in stream.issued) < 0.25
    switch = len(stream.issued)
    stream.run(100, spread=2.6)  # the unseen policy's spread against the one predicted
    flags = [flag for _, _, _, flag, *_ in stream.issued[switch:]]
    assert any(flags[:20]), "not raised within 2 s"
    raised = flags.index(True)
    assert all(flags[raised:]), "the flag flickers while the OV stays out of distribution"
    # the online scale has adapted the ellipses meanwhile, the OOD score still says it
    assert np.all(stream.recalibrator.scales > 3.0) and stream.issued[-1][4] > 0.5
    back = len(stream.issued)
    stream.run(100, spread=1.0)
    flags = [flag for _, _, _, flag, *_ in stream.issued[back:]]
    assert not flags[-1] and flags.index(False) < 30


def test_the_ood_score_is_judged_against_the_validation_scores():
    # a model whose validation spread was already 2x: a 2x spread on the track is in distribution
    residual = 2.0 * np.random.default_rng(1).standard_normal((3000, N, 2))
    offline = fit_offline((residual ** 2).sum(axis=-1))
    stream = Stream(OnlineRecalibrator(SETTINGS, N, offline), seed=4).run(800, spread=2.0)
    assert not any(flag for _, _, _, flag, *_ in stream.issued)


def test_calibration_imports_only_base_modules():
    path = Path(__file__).resolve().parents[2] / "src" / "kmdkl_racing" / "prediction" / "calibration.py"
    imported = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            imported.add(node.module)
    assert imported <= {"metrics", "trajectory"}, imported


LOCAL = replace(SETTINGS, local_window=0.5, local_steps=6)


def test_local_inflation_widens_every_step_within_a_second_of_a_burst():
    """Step 12's own misses arrive 1.2 s after a burst; the short steps' ones within tenths of a
    second: with local inflation the ellipses of every step widen before step 12 has seen a miss
    (over seeds 0-4 the multiplier passes 2 after 0.6-0.7 s, and 7-15 after 0.8 s: the 0.5-s
    window's median turns when half its scores are from after the burst)."""
    plain, local = (Stream(OnlineRecalibrator(settings, N), seed=3).run(400, spread=1.0) for settings in (SETTINGS, LOCAL))
    for stream in (plain, local):
        stream.run(10, spread=4.0)  # 1.0 s of a 16x larger variance
    assert local.recalibrator.local_multiplier > 4.0
    assert local.issued[-1][1][N - 1] > 4.0 * plain.issued[-1][1][N - 1]
    assert local.recalibrator.status()["local_multiplier"] == local.recalibrator.local_multiplier


def test_local_inflation_only_adds_to_a_calibrated_predictor_never_shrinks_and_keeps_the_bound():
    """The conformal scales are those without inflation, so a calibrated predictor covers at
    least nominally; the median of the ~30 recent short-step scores is above its validation
    median half the time, which widens the ellipses a little (seeds 4-6: 2-6 points over at
    1 sigma, 1-4 at 2 sigma)."""
    for seed in (4, 5, 6):
        calibrated = Stream(OnlineRecalibrator(LOCAL, N), seed=seed).run(1100, spread=1.0)
        for step in (0, 5, 11):
            for k, value in calibrated.coverage(100, 1100, step).items():
                assert NOMINAL_COVERAGE[k] - 0.03 <= value <= NOMINAL_COVERAGE[k] + 0.08, (seed, step, k, value)
    exact = Stream(OnlineRecalibrator(LOCAL, N), seed=4).run(100, spread=0.01)
    assert exact.recalibrator.local_multiplier == 1.0
    wild = Stream(OnlineRecalibrator(LOCAL, N), seed=4).run(50, spread=100.0)
    assert wild.recalibrator.local_multiplier > 25.0
    assert np.all(wild.recalibrator.scales <= 25.0 + 1e-9)


def test_local_inflation_is_off_by_default_and_outside_online_mode():
    for settings in (SETTINGS, replace(LOCAL, mode="offline")):
        stream = Stream(OnlineRecalibrator(settings, N)).run(100, spread=4.0)
        assert stream.recalibrator.local_multiplier == 1.0
        assert not stream.recalibrator._short  # nothing kept that no inflation reads


def test_the_conformal_scales_are_those_without_inflation_and_the_issued_ones_never_smaller():
    plain, local = (Stream(OnlineRecalibrator(settings, N), seed=7) for settings in (SETTINGS, LOCAL))
    for spread in (1.0, 4.0, 1.0, 0.5):
        for stream in (plain, local):
            stream.run(100, spread=spread)
        assert np.allclose(local.recalibrator.conformal_scales()[2], plain.recalibrator.scales, rtol=1e-12)
    issued_plain = np.array([scale for _, scale, *_ in plain.issued])
    issued_local = np.array([scale for _, scale, *_ in local.issued])
    assert np.all(issued_local >= issued_plain * (1.0 - 1e-12)) and np.any(issued_local > issued_plain)


# ---------------------------------------------------------------- the conformal OOD alarm
def test_the_conformal_threshold_is_the_finite_sample_quantile_and_bounds_the_false_alarms():
    from kmdkl_racing.prediction.calibration import ConformalOOD

    scores = np.arange(1, 100) / 100.0  # 99 scores 0.01 .. 0.99
    alarm = ConformalOOD.fit(scores, 0.05, 3, "test")
    assert alarm.threshold == pytest.approx(0.95)  # the ceil(100 * 0.95) = 95th smallest
    assert np.mean(scores > alarm.threshold) <= 0.05
    fresh = np.random.default_rng(0).uniform(0.0, 1.0, 20000)  # more draws of the same distribution
    assert np.mean(fresh > ConformalOOD.fit(np.random.default_rng(1).uniform(0, 1, 999), 0.05, 1, "t").threshold) \
        <= 0.05 + 0.01
    with pytest.raises(ValueError, match="too few for alpha"):
        ConformalOOD.fit(scores[:10], 0.05, 1, "test")
    with pytest.raises(ValueError, match="alpha must lie"):
        ConformalOOD.fit(scores, 1.5, 1, "test")
    # model.json: the calibration section carries it, and a malformed one is refused
    offline = replace(OfflineCalibration.identity(N), ood_conformal=alarm.to_dict())
    again = OfflineCalibration.from_dict(offline.to_dict())
    assert again.ood_conformal == alarm.to_dict()
    assert "ood_conformal" not in OfflineCalibration.identity(N).to_dict()
    with pytest.raises(ValueError, match="ood_conformal"):
        OfflineCalibration.from_dict(dict(offline.to_dict(), ood_conformal={"threshold": 2.0, "alpha": 0.05,
                                                                             "scores": 9, "races": 1, "source": "x"}))


def test_the_conformal_alarm_is_up_exactly_while_the_score_is_above_the_models_threshold():
    from kmdkl_racing.prediction.calibration import ConformalOOD

    offline = replace(OfflineCalibration.identity(N),
                      ood_conformal=ConformalOOD(0.3, 0.05, 1000, 10, "test").to_dict())
    conformal = replace(SETTINGS, ood_alarm="conformal")
    recalibrator = OnlineRecalibrator(conformal, N, offline)
    assert recalibrator.ood_threshold == 0.3
    stream = Stream(recalibrator, seed=3).run(600, spread=1.0)
    stream.run(120, spread=2.6)
    issued = [(flag, score) for _, _, _, flag, score, _ in stream.issued]
    assert any(flag for flag, _ in issued)
    # no hysteresis: every issued prediction's flag is its score against the threshold (the flag is
    # set from the score the prediction carries, at the same update)
    assert all(flag == (score > 0.3) for flag, score in issued)
    # without a threshold in the model the flag falls back to ood_thresholds (and says so in the log)
    assert OnlineRecalibrator(conformal, N).ood_threshold is None
    with pytest.raises(ValueError, match="ood_alarm must be one of"):
        OnlineRecalibrator(replace(SETTINGS, ood_alarm="sometimes"), N)


# ---------------------------------------------------------------- the passing band's own group

def _offline(scale, band_scale=None):
    quantiles = {level: np.full(N, scale * chi2_2_quantile(level)) for level in (0.5, 0.8, 0.9, 0.95, 0.99)}
    band = None if band_scale is None else _offline(band_scale)
    return OfflineCalibration(np.full(N, scale), np.ones(N), quantiles, 100, band=band,
                              band_gap=None if band is None else (0.0, 2.0))


def _prediction(stamp, spread_mean=0.0):
    mean = np.array([truth(stamp + DT * h) for h in range(1, N + 1)]) + spread_mean
    return TrajectoryDistribution("synthetic", stamp, DT, np.zeros((N, 4)), np.zeros((N, 4, 4)), mean, np.zeros(N),
                                  np.tile(SIGMA ** 2 * np.eye(2), (N, 1, 1)))


def test_band_predictions_start_from_the_band_scales_and_learn_apart_from_the_others():
    recalibrator = OnlineRecalibrator(replace(SETTINGS, band=(0.0, 2.0)), N, _offline(1.0, band_scale=9.0))
    assert np.allclose(recalibrator.calibrate(_prediction(0.0), gap=1.0).covariance_scale, 9.0)
    assert np.allclose(recalibrator.calibrate(_prediction(0.0), gap=3.0).covariance_scale, 1.0)
    assert np.allclose(recalibrator.calibrate(_prediction(0.0)).covariance_scale, 1.0)  # no gap: the others
    assert recalibrator.status()["band_scales"] == pytest.approx([9.0] * N)
    # out-of-band predictions 3 sigma off: their scales grow; the band's stay where they started
    rng = np.random.default_rng(0)
    for index in range(300):
        stamp = DT * (index + 1)
        recalibrator.calibrate(_prediction(stamp, 3.0 * SIGMA * rng.standard_normal((N, 2))), gap=5.0)
        recalibrator.observe(stamp, truth(stamp))
    assert np.all(recalibrator.scales > 3.0)
    # the band learnt only from its own prediction, which held the OV: one step down at most
    band = recalibrator.conformal_scales(1)[2]
    assert np.all(band <= 9.0 + 1e-9) and np.all(band >= 9.0 * math.exp(-SETTINGS.step_size * 0.14))
    recalibrator.reset()
    assert np.allclose(recalibrator.scales, 1.0) and np.allclose(recalibrator.conformal_scales(1)[2], 9.0)


def test_the_band_group_can_learn_at_a_step_size_of_its_own():
    """`band_step_size`: every miss of a band prediction moves the band's log-scales by that gamma, the
    others' by `step_size`; null: both by `step_size`."""
    def misses(settings, gap):
        recalibrator = OnlineRecalibrator(settings, N, _offline(1.0, band_scale=1.0))
        for index in range(5 + N):  # 5 predictions 20 sigma off: every step of each misses both ellipses
            stamp = DT * (index + 1)
            if index < 5:
                recalibrator.calibrate(_prediction(stamp, np.full((N, 2), 20.0 * SIGMA)), gap=gap)
            recalibrator.observe(stamp, truth(stamp))
        return np.log(recalibrator.conformal_scales(1 if gap < 2.0 else 0)[2])
    fast = replace(SETTINGS, band=(0.0, 2.0), band_step_size=0.2)
    moved = misses(fast, 1.0)
    assert np.allclose(moved, moved[0]) and moved[0] == pytest.approx(5 * 0.2 * (1.0 - TARGET_MISS[2]))
    assert misses(fast, 5.0)[0] == pytest.approx(5 * SETTINGS.step_size * (1.0 - TARGET_MISS[2]))
    assert misses(replace(SETTINGS, band=(0.0, 2.0)), 1.0)[0] == pytest.approx(misses(fast, 5.0)[0])
    with pytest.raises(ValueError, match="calibration_band_step_size must be positive"):
        replace(SETTINGS, band_step_size=0.0).check()


def test_without_a_band_every_prediction_is_in_one_group_as_before():
    offline = _offline(2.0, band_scale=9.0)
    one, banded = OnlineRecalibrator(SETTINGS, N, offline), OnlineRecalibrator(replace(SETTINGS, band=(0.0, 2.0)), N,
                                                                                _offline(2.0))
    for gap in (1.0, 5.0):
        assert np.allclose(one.calibrate(_prediction(0.0), gap=gap).covariance_scale, 2.0)
    # a model without a band calibration: the band starts from the validation scales
    assert np.allclose(banded.calibrate(_prediction(0.0), gap=1.0).covariance_scale, 2.0)


def test_a_band_calibration_round_trips_and_a_malformed_one_is_refused():
    offline = _offline(2.0, band_scale=9.0)
    back = OfflineCalibration.from_dict(offline.to_dict(), N)
    assert back.band_gap == (0.0, 2.0) and np.allclose(back.band.scales, 9.0)
    assert OfflineCalibration.from_dict(_offline(2.0).to_dict(), N).band is None
    data = offline.to_dict()
    with pytest.raises(ValueError, match="band: gap"):
        OfflineCalibration.from_dict(dict(data, band=dict(data["band"], gap=[2.0, 1.0])), N)
    with pytest.raises(ValueError, match="covariance_scale"):
        OfflineCalibration.from_dict(dict(data, band=dict(data["band"], covariance_scale=[-1.0] * N)), N)
